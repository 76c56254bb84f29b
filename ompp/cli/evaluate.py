"""``ompp eval``, ``ompp data`` and ``ompp settings``: scoring on a data set, fetching
one, and printing the configuration a command would run with."""

from __future__ import annotations

from pathlib import Path

from ompp.cli.paths import check_outputs, write_results
from ompp.cli.settings import build_config, log, resolve_device
from ompp.common.errors import OmppInputError
from ompp.evaluation.downloads import ARCHIVES
from ompp.evaluation.scores import SUMMARY


def cmd_settings(args) -> int:
    """Print every field of the configuration a command with these options would run with,
    and each field's valid values."""
    print(build_config(args).as_text(ranges=True), end="")
    return 0


def cmd_data(args) -> int:
    from ompp.common.outputs import check_work_folder
    from ompp.evaluation.downloads import download, download_root, from_file
    root = check_work_folder(args.to, "--to") if args.to else download_root()
    if args.from_file:
        from_file(args.name, args.from_file, root, log=log)
    else:
        download(args.name, root, url=args.url, sha256=args.sha256, log=log)
    return 0


def cmd_eval(args) -> int:
    from ompp.evaluation.datasets import list_videos
    from ompp.evaluation.downloads import locate
    from ompp.evaluation.evaluate import evaluate_video, format_table
    from ompp.common.options import RunOptions
    from ompp.evaluation.options import EvalOptions
    from ompp.evaluation.tapvid_pickle import is_tapvid_pickle, unpack
    from ompp.run.jobs import PrefixLog, Task, run_tasks
    cfg = build_config(args)
    if args.against_chain and args.no_baseline:
        raise OmppInputError("--against-chain compares with chained flow: expected it "
                             "without --no-baseline")
    work = Path(args.work)
    dataset = args.dataset
    if dataset in ARCHIVES and not Path(dataset).exists():
        dataset = locate(dataset)
    if is_tapvid_pickle(dataset):
        check_outputs(work=work)
        size = args.tapvid_size or None
        dataset = unpack(dataset, work / "tapvid" / f"{Path(dataset).stem}_{size or 'stored'}",
                         size)
        log(f"[eval] {args.dataset}: TAP-Vid pickle, {len(list_videos(dataset))} videos "
            f"at {f'{size}x{size}' if size else 'their stored size'} in {dataset}")
    videos = list_videos(dataset, args.truth)
    if args.videos:
        names = [n.strip() for n in args.videos.split(",") if n.strip()]
        unknown = [n for n in names if n not in {v.name for v in videos}]
        if unknown or not names:
            raise OmppInputError(
                f"--videos {args.videos!r}: {', '.join(map(repr, unknown)) or 'no name'} "
                f"not in {args.dataset}; expected names among "
                f"{', '.join(v.name for v in videos)}")
        videos = [v for v in videos if v.name in names]
    from ompp.evaluation.badja import is_joint_video, load_joint_video
    from ompp.evaluation.datasets import load_annotated
    for v in videos:   # damaged or inconsistent annotations: one line, before any work
        if args.truth is None and is_joint_video(v):
            load_joint_video(v)
        else:
            load_annotated(v, args.truth)
    if args.out:
        from ompp.common.outputs import check_output
        check_output(args.out, "--out")
    check_outputs(work=work)
    device = resolve_device(args.device)
    parallel = args.jobs > 1 or args.ray
    scoring = EvalOptions(baseline=not args.no_baseline,
                          occlusion_variants=tuple(args.also_occlusion), truth=args.truth,
                          frames=args.frames,
                          run=RunOptions(device=device))
    tasks = [Task(v.name, evaluate_video, (v, cfg, args.mode, work / v.name, scoring.but(
                  run=scoring.run.but(log=PrefixLog(v.name) if parallel else log))))
             for v in videos]
    # serial runs keep the process's threads (--threads); workers take one each by default
    outcomes = run_tasks(tasks, jobs=args.jobs, threads=(args.threads or 1) if parallel
                         else None, ray_address=args.ray, log=log)
    results = {o.name: o.value for o in outcomes if o.ok}
    for name, r in results.items():
        m = r["ompp"]
        log(f"[eval] {name}: " + " ".join(f"{k} {m.get(k):.1f}" for k in SUMMARY
                                          if m.get(k) is not None))
    failed = [o for o in outcomes if not o.ok]
    head = f"mode {args.mode}, preset {cfg.name}, ablation {args.ablation}, seed {cfg.train.seed}"
    log("\n" + head)
    if results:
        log(format_table(results))
    if results and args.against_chain:
        from ompp.evaluation.against_chain import format_comparison
        log("\nthe fit against chained flow, point by point (% within N px at 256x256; "
            "median px)\n" + format_comparison({v: r["ompp"].detail for v, r in
                                                  results.items()}))
    for o in failed:
        log(f"failed: {o.name}: {o.error}")
    if args.out:
        write_results(Path(args.out), head, results, [f"{o.name}: {o.error}" for o in failed])
        log(f"[eval] wrote {args.out}")
    return 1 if failed else 0
