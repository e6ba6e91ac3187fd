"""Packs: K jobs one worker trains as one vmapped program (`ablate run --pack K|auto`, issue 23).

A pack is up to K pending jobs that share the compiled program: the same algorithm and static choices, the
same evaluation env (so the same dimensions) and the same steps and evaluation schedule (`key.pack_key`).
They may differ in seed, numeric choices (learning rates, beta, expectile, ...), data-side choices and
dataset: datasets of one env are stacked on the device, each member sampling within its own size.

- `key`: which jobs may share a pack (plain Python: the claim's key and the planner's estimate read it).
- `trainer`: the training loop of a pack (JAX): each member's state resumed from its own checkpoint, one
  program per chunk, one lockstep evaluation of all members, each member's rows and checkpoints under its
  own job; a member that diverges, ends, or leaves (cancelled, pruned, lease lost) is frozen while the
  others go on.
- `serve`: the worker's loop for packs: one claim for the K jobs, heartbeats for all their leases, and
  what each member's end means for its job.
- `probe`: `--pack auto`: 1 on a CPU (packing does not pay there, docs/PERFORMANCE.md); on an accelerator
  the largest K that fits its memory and still raises aggregate steps/s, measured once per program shape.
"""
