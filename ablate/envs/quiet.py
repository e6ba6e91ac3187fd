"""Keep MuJoCo's model-compiler chatter out of the terminal and out of the user's working directory.

MuJoCo's default warning handler prints every compiler warning (dm_control's and gymnasium's cheetah models
use the deprecated `settotalmass`) and appends it to MUJOCO_LOG.TXT in the current directory; dm_control
repeats it through absl. Routed to Python logging instead, a warning stays visible at DEBUG level on the
`ablate.envs.mujoco` logger.
"""

from __future__ import annotations

import functools
import logging

from ablate import settings

log = logging.getLogger("ablate.envs.mujoco")


def _log_warning(message: str) -> None:
    log.debug("MuJoCo: %s", message)


@functools.cache  # once per process
def quiet_mujoco() -> None:
    """Call before the first model is built (and before dm_control is imported: it reads MUJOCO_GL)."""
    settings.headless_mujoco()
    import mujoco

    mujoco.set_mju_user_warning(_log_warning)
    try:
        import absl.logging

        absl.logging.set_verbosity(absl.logging.ERROR)
    except ImportError:  # absl comes with dm_control; gymnasium-only installs do not need it
        pass
