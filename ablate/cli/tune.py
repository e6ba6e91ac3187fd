"""`ablate tune FILE`: an Optuna search whose trials are ordinary jobs, trained by the local worker pool, by
workers elsewhere (--workers 0), or by a Slurm array it submits for the study (--slurm)."""

from __future__ import annotations

from pathlib import Path

import typer

from ablate.cli import submit as submit_cli
from ablate.cli._filters import DB_OPTION
from ablate.cli.run import MIRROR_HELP
from ablate.errors import UserError

ORDER = 25


def register(app: typer.Typer) -> None:
    app.command("tune")(tune)


def tune(
    context: typer.Context,
    file: Path = typer.Argument(..., help="The tune file (YAML); its format is described in the README."),
    trials: int | None = typer.Option(None, "--trials", help="Trials in the study in all (default: the file's)."),
    workers: int | None = typer.Option(None, "--workers", "-w", help="Local worker processes (default 2); each is "
                                       "pinned to a core when there are enough. 0: train none here (workers "
                                       "elsewhere: ablate submit --slurm --sweep STUDY), with --pending. With "
                                       "--slurm: the array's workers (default 2)."),
    pending: int | None = typer.Option(None, "--pending", help="Jobs kept pending for the workers (default: "
                                       "--workers): as many as there are workers, on a cluster its array's."),
    slurm: bool = typer.Option(False, "--slurm", help="Train on Slurm: submit one job array for the study (the "
                               "options below, as ablate submit's) and train nothing here."),
    partition: str | None = submit_cli.PARTITION_OPTION,
    time_limit: str | None = submit_cli.TIME_OPTION,
    cpus_per_worker: int = submit_cli.CPUS_OPTION,
    gpus_per_worker: float = submit_cli.GPUS_OPTION,
    mem: str | None = submit_cli.MEM_OPTION,
    account: str | None = submit_cli.ACCOUNT_OPTION,
    qos: str | None = submit_cli.QOS_OPTION,
    constraint: str | None = submit_cli.CONSTRAINT_OPTION,
    exclude: str | None = submit_cli.EXCLUDE_OPTION,
    gpu_type: str | None = submit_cli.GPU_TYPE_OPTION,
    sbatch: list[str] | None = submit_cli.SBATCH_OPTION,
    setup: list[str] | None = submit_cli.SETUP_OPTION,
    venv: str | None = submit_cli.VENV_OPTION,
    compile_cache: str = submit_cli.COMPILE_CACHE_OPTION,
    signal_delay: int = submit_cli.SIGNAL_DELAY_OPTION,
    pack: str = submit_cli.PACK_OPTION,
    db: str | None = DB_OPTION,
    metric: str | None = typer.Option(None, "--metric", help="Per-job score of the objective: running, last or "
                                      "best (default: the file's; fixed when the study is created)."),
    lease: float = typer.Option(120.0, "--lease", help="Seconds a job's lease lasts without a heartbeat."),
    best: bool = typer.Option(False, "--best", help="Show the best trial, its score over the seeds and its "
                              "baseline block; trains nothing."),
    write: Path | None = typer.Option(None, "--write", help="With --best: write a sweep file starting from the "
                                      "best trial (its baseline: block) to this path."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Check the file (and the study it resumes, if any) and "
                                 "show what would be searched; train and write nothing."),
    mirror: list[str] | None = typer.Option(None, "--mirror", metavar="tensorboard[:DIR]|wandb[:PROJECT]",
                                            help=MIRROR_HELP + " With --slurm a DIR must be on storage every "
                                            "node sees."),
) -> None:
    """Tune a baseline with Optuna: trials are jobs in the database, pruned on their evaluations.

    The study resumes where it stopped: run the same command again after Ctrl-C or a crash. The study lives
    beside the database (SQLite: FILE.optuna.log; PostgreSQL: the same database), where optuna-dashboard
    reads it.

    Example: ablate tune sweeps/tune-crr.yaml --trials 40 --workers 2
    On a cluster: ablate tune FILE --slurm --workers 32 --partition gpu (one command), or
    ablate tune FILE --workers 0 --pending 32 and beside it ablate submit --slurm --workers 32 --sweep STUDY.
    """
    from ablate.cli.plan import read_sweep
    from ablate.mirror import mirror_arguments, parse_mirrors
    from ablate.settings import db_url, home
    from ablate.tune.spec import build_tune

    _check_slurm_only_options(context, slurm)
    if slurm and workers == 0:
        raise UserError("--slurm --workers 0 would submit an array without workers; say how many (default 2)")
    workers = 2 if workers is None else workers
    if workers < 0:
        raise UserError(f"--workers must be 0 or more, not {workers}")
    if pending is not None and pending < 1:
        raise UserError(f"--pending must be at least 1, not {pending}")
    if workers == 0 and pending is None:
        raise UserError("--workers 0 trains nothing here: say how many workers train elsewhere with --pending N "
                        "(the size of the Slurm array)")
    if trials is not None and trials < 1:
        raise UserError(f"--trials must be at least 1, not {trials}")
    if write is not None and not best:
        raise UserError("--write needs --best (it writes the best trial's baseline)")
    if dry_run and best:
        raise UserError("--dry-run checks a study before it runs; --best trains nothing already, drop one of them")
    mirrors = parse_mirrors(mirror)
    if mirrors and (best or (workers == 0 and not slurm)):
        raise UserError("--mirror is for the workers this command starts: "
                        + ("--best trains nothing" if best else "with --workers 0, give --mirror to the workers "
                           "elsewhere (ablate submit --mirror, ablate worker --mirror)"))
    spec = build_tune(read_sweep(file), str(file), metric)
    url = db_url(db)
    array = None
    if slurm:
        if best:
            raise UserError("--best trains nothing: drop --slurm")
        array = _array_plan(submit_cli.submit_request(
            "slurm", workers, url, spec.name, None, lease, partition=partition, time=time_limit,
            cpus_per_worker=cpus_per_worker, gpus_per_worker=gpus_per_worker, mem=mem, account=account, qos=qos,
            constraint=constraint, exclude=exclude, gpu_type=gpu_type, sbatch=sbatch, setup=setup, venv=venv,
            compile_cache=compile_cache, signal_delay_s=signal_delay, pack=pack,
            mirrors=tuple(mirrored.argument() for mirrored in mirrors)), dry_run)
    if dry_run:
        _dry_run(spec, url, trials or spec.file.trials)
        if array is not None:
            from ablate.cluster.submit import dry_run_lines

            for line in dry_run_lines(array):
                typer.echo(line)
    elif best:
        _best(spec, url, write)
    else:
        home()
        for mirrored in mirrors:
            typer.echo(f"mirroring to {mirrored.kind} {mirrored.target}")
        code = _tune(spec, url, trials or spec.file.trials, 0 if slurm else workers, pending or workers, lease, array,
                     mirror_arguments(mirrors))
        if code:
            raise typer.Exit(code)


# the options that shape the Slurm array: they mean something with --slurm only
_SLURM_ONLY = ("partition", "time_limit", "cpus_per_worker", "gpus_per_worker", "mem", "account", "qos",
               "constraint", "exclude", "gpu_type", "sbatch", "setup", "venv", "compile_cache", "signal_delay", "pack")


def _check_slurm_only_options(context: typer.Context, slurm: bool) -> None:
    if slurm:
        return
    for parameter in context.command.params:
        source = context.get_parameter_source(parameter.name)
        if parameter.name in _SLURM_ONLY and source is not None and source.name == "COMMANDLINE":
            raise UserError(f"{parameter.opts[0]} shapes the Slurm array: add --slurm (or drop it)")


def _array_plan(request, dry_run: bool):
    """The checked plan of the study's Slurm array (every submit flag checked; nothing made on a dry run)."""
    from ablate.cluster import submit as cluster

    plan = cluster.plan(request, dry_run=True)
    return plan if dry_run else cluster.plan(request, dry_run=False)


def _tune(spec, url: str, trials: int, workers: int, pending: int, lease: float, array=None,
          worker_args: list[str] | None = None) -> int:
    from ablate.plan.summary import count_text
    from ablate.progress import summary_line
    from ablate.tune.driver import Tuner, run
    from ablate.tune.storage import StudyLock, dashboard_target
    from ablate.tune.study import check_sweep_is_the_studys, open_study
    from db import open_store

    with open_store(url) as store, StudyLock(url, spec.name):
        check_sweep_is_the_studys(store.engine, spec)
        study = open_study(spec, url, create=True)
        tuner = Tuner(spec, study, store, trials, pending, out=lambda line: typer.echo(line))
        if array is not None:
            where = f"{count_text(pending, 'job')} kept pending for the Slurm array's {array.shape.describe()}"
        elif workers:
            where = count_text(workers, "worker")
        else:
            where = (f"no local worker, {count_text(pending, 'job')} kept pending for workers elsewhere "
                     f"(ablate submit --slurm --workers {pending} --sweep {spec.name})")
        typer.echo(f"study {spec.name}: {tuner.counted()} of {count_text(trials, 'trial')} started; {where} "
                   f"(optuna-dashboard {dashboard_target(url)})")
        if array is not None:
            _submit_array(tuner, store, array)
        code = run(tuner, url, workers, lease, worker_args=worker_args or [])
        counts: dict[str, int] = {}
        for trial in tuner.started():
            counts[trial.state.name.lower()] = counts.get(trial.state.name.lower(), 0) + 1
        jobs = summary_line(store.counts(spec.name)) if tuner.pending_jobs() or _planned(store, spec.name) else "none"
        typer.echo(f"study {spec.name}: " + ", ".join(f"{n} {state}" for state, n in counts.items())
                   + f"; jobs: {jobs}")
        if code == 0:
            typer.echo(f"next: ablate tune {spec.source.name} --best, or ablate report --study {spec.name}")
        return code


def _submit_array(tuner, store, array) -> None:
    """Plan the first trials (the array's tasks find jobs waiting), then submit the array for the study: its
    workers stay for the next trials while this tuner holds the study's lock (ablate.worker, --linger)."""
    from db import JobFilter

    for note in array.notes:
        typer.echo(note, err=True)
    submit_cli.warn_about_connections(store, array)
    tuner.tick()
    submit_cli.submit_planned(array, store.pending_count(JobFilter(sweep=tuner.tune.name)))


def _planned(store, name: str) -> bool:
    return any(progress.sweep == name for progress in store.sweep_progress())


def _dry_run(spec, url: str, trials: int) -> None:
    """What `ablate tune` would search, after every check that reads: the file, and (when the database and
    the study are there) that the study asks the same question and its sweep is the study's."""
    from ablate.plan.summary import count_text
    from ablate.tune.storage import dashboard_target, study_names
    from ablate.tune.study import check_objective, check_sweep_is_the_studys
    from db.engine import make_engine
    from db.migrate import check, read_state

    engine = make_engine(url)
    try:
        state = read_state(engine)
        check(state)
        if state.exists and not state.fresh:
            check_sweep_is_the_studys(engine, spec)
    finally:
        engine.dispose()
    resumed = spec.name in study_names(url)
    if resumed:
        check_objective(spec, url)
    per_trial = len(spec.datasets) * len(spec.seeds)
    typer.echo(f"study {spec.name}: {spec.baseline.algo} from {spec.baseline.preset}, {count_text(trials, 'trial')} "
               f"of {count_text(per_trial, 'job')} each ({count_text(len(spec.datasets), 'dataset')} x "
               f"{count_text(len(spec.seeds), 'seed')}, {spec.file.train.steps:,} steps), scored by "
               f"{spec.metric} {spec.file.score}")
    for param in spec.space:
        typer.echo(f"  {param.key}: {param.describe()}")
    where = f"it resumes study {spec.name!r} in" if resumed else "a new study would go into"
    typer.echo(f"dry run: nothing was trained or written; {where} {dashboard_target(url)}")


def _best(spec, url: str, write: Path | None) -> None:
    from ablate.outputs import check_output
    from ablate.report.frame import reading
    from ablate.tune import best
    from ablate.tune.study import open_study

    if write is not None:
        check_output(write, "--write", url)  # before anything is read
    study = open_study(spec, url, create=False)
    with reading(url) as store:
        found = best.best_trial(spec, study, store)
    typer.echo(best.render(spec, found))
    if write is not None:
        best.write(write, spec, found, url)
        typer.echo(f"wrote {write}: plan it with `ablate plan {write}` (add ablations first)")
