"""jobs.device and jobs.pack_size: where a job's latest attempt trains (e.g. 'cuda:0 NVIDIA H100', 'cpu')
and how many jobs its worker trained with it as one program (1: alone; `ablate run --pack`).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-18
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("device", sa.String(200)))
        batch.add_column(sa.Column("pack_size", sa.Integer))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:  # SQLite drops a column by rebuilding the table
        batch.drop_column("pack_size")
        batch.drop_column("device")
