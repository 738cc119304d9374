"""`recon`: run the engine locally, serve the API, run a worker, or drive a running service."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

DEFAULT_URL = os.environ.get("RECON_URL", "http://127.0.0.1:8000")


def _split_key(value: str) -> tuple[Path, str | None]:
    """PATH or PATH:KEY; a path that exists as given keeps any colon in its name."""
    if Path(value).exists():
        return Path(value), None
    head, sep, key = value.rpartition(":")
    if sep and head and key and Path(head).exists():
        return Path(head), key
    return Path(value), None


def _parse_inputs(pairs: list[str], axes: list[str], spec: object) -> dict[str, Path]:
    """The files of --input ROLE=PATH[:KEY]; each KEY and each --axes ROLE=LETTERS goes into
    the spec's `inputs` (a dict as read from JSON), as the spec itself would say them."""
    inputs = {}
    layout: dict[str, dict[str, str]] = {}
    for pair in pairs:
        role, sep, value = pair.partition("=")
        if not sep or not role or not value:
            raise SystemExit(f"--input takes ROLE=PATH or ROLE=PATH:KEY, got {pair!r}")
        inputs[role], key = _split_key(value)
        if key is not None:
            layout.setdefault(role, {})["key"] = key
    for pair in axes:
        role, sep, letters = pair.partition("=")
        if not sep or not role or not letters:
            raise SystemExit(f"--axes takes ROLE=LETTERS (e.g. mask=HWT), got {pair!r}")
        layout.setdefault(role, {})["axes"] = letters
    if layout and isinstance(spec, dict):
        given = spec.setdefault("inputs", {})
        for role, fields in layout.items():
            if isinstance(given, dict):
                given.setdefault(role, {}).update(fields)
    return inputs


def cmd_run(args: argparse.Namespace) -> int:
    from api_schemas import InputProblem, parse_spec
    from workers.pipeline import run_files

    try:
        from api_schemas import load_json
        from api_schemas.inputs import check_role_names

        raw = load_json(Path(args.spec).read_bytes())
        inputs = _parse_inputs(args.input, args.axes, raw)
        spec = parse_spec(raw)
        check_role_names(spec, list(inputs))
        report = run_files(spec, inputs, Path(args.out))
    except InputProblem as exc:
        print(f"recon run: {exc.detail}", file=sys.stderr)
        return 2
    except Exception as exc:
        from engine.errors import SolverDiverged

        if isinstance(exc, SolverDiverged):
            print(f"recon run: {exc}", file=sys.stderr)
            return 3
        raise
    summary = {
        "out": str(Path(args.out).resolve()),
        "residual": report.residual,
        "timings_s": report.timings_s,
    }
    if report.metrics is not None:
        summary["metrics"] = report.metrics.model_dump()
    from recon_io.writers import finite_json

    print(json.dumps(finite_json(summary), indent=2, allow_nan=False))
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from recon_cli.serve import serve

    return serve(args.host, args.port, Path(args.data_dir) if args.data_dir else None, args.workers)


def cmd_worker(args: argparse.Namespace) -> int:
    from workers.worker import run_worker

    run_worker(
        burst=args.burst,
        max_jobs=args.max_jobs,
        max_rss_mb=args.max_memory_mb,
        device=args.device,
    )
    return 0


def _client(args: argparse.Namespace):
    from recon_cli.client import Client

    return Client(args.url, api_key=os.environ.get("RECON_API_KEY"))


def _matching(args: argparse.Namespace, client) -> list[dict]:
    return client.jobs(state=args.state, system=args.system, tag=args.tag, since=args.since)


def cmd_submit(args: argparse.Namespace) -> int:
    spec = json.loads(Path(args.spec).read_text())
    status = _client(args).submit(
        spec,
        _parse_inputs(args.input, args.axes, spec),
        tags=args.tag or None,
        idempotency_key=args.idempotency_key,
    )
    print(json.dumps(status, indent=2))
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    print(json.dumps(_client(args).status(args.job_id), indent=2))
    return 0


def cmd_wait(args: argparse.Namespace) -> int:
    from recon_cli.batch import printer

    client = _client(args)
    ids = list(args.job_id) or [j["id"] for j in _matching(args, client)]
    if not ids:
        print("recon wait: no job matches", file=sys.stderr)
        return 1
    statuses = client.wait_all(ids, timeout_s=args.timeout, on_status=printer())
    print(file=sys.stderr)
    print(json.dumps(statuses[ids[0]] if len(ids) == 1 else statuses, indent=2))
    return 0 if all(s["state"] == "COMPLETE" for s in statuses.values()) else 1


def cmd_list(args: argparse.Namespace) -> int:
    for job in _matching(args, _client(args)):
        print(
            f"{job['id']}  {job['state']:<14} {job['system']:<18} {job['created_at']}  "
            + ",".join(job["tags"])
        )
    return 0


def cmd_cancel(args: argparse.Namespace) -> int:
    print(json.dumps(_client(args).cancel(args.job_id), indent=2))
    return 0


def cmd_finish(args: argparse.Namespace) -> int:
    print(json.dumps(_client(args).finish(args.job_id), indent=2))
    return 0


def cmd_reprocess(args: argparse.Namespace) -> int:
    client = _client(args)
    spec = json.loads(Path(args.spec).read_text())
    tags = args.new_tag or None
    jobs = _matching(args, client)
    for job in jobs:
        new = client.reprocess(job["id"], spec, tags)
        print(f"{job['id']} -> {new['id']}")
    print(f"recon reprocess: {len(jobs)} jobs queued again", file=sys.stderr)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from recon_cli.batch import format_rows, report_rows

    client = _client(args)
    rows = report_rows(client, _matching(args, client), args.provenance)
    text = format_rows(rows, args.format)
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def cmd_fetch(args: argparse.Namespace) -> int:
    for path in _client(args).fetch(args.job_id, args.out, args.name or None):
        print(path)
    return 0


def cmd_keys_add(args: argparse.Namespace) -> int:
    from service.auth import add_key

    path = Path(args.file or os.environ.get("RECON_API_KEYS_FILE", ""))
    if not str(path):
        print("recon keys add: give --file or set RECON_API_KEYS_FILE", file=sys.stderr)
        return 2
    print(add_key(path, args.name))
    print(
        f"recon keys add: key for {args.name!r} printed above, only its hash kept in {path}",
        file=sys.stderr,
    )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from recon_cli.demo import demo

    return demo(Path(args.out), stay=args.stay)


def _env_int(name: str) -> int | None:
    value = os.environ.get(name)
    return int(value) if value else None


def _add_input_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--input",
        action="append",
        default=[],
        metavar="ROLE=PATH[:KEY]",
        help="a role's file; KEY names the array in a .mat/.npz/.h5 (spec: inputs.ROLE.key)",
    )
    p.add_argument(
        "--axes",
        action="append",
        default=[],
        metavar="ROLE=LETTERS",
        help="the stored axis order of ROLE's array, e.g. mask=HWT (spec: inputs.ROLE.axes)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="recon", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="reconstruct in this process; write a job's outputs to --out")
    p.add_argument("spec", help="job spec JSON file")
    _add_input_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("serve", help="the API plus one worker; a private Redis if no REDIS_URL")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--data-dir", default=None, help="artifact store (default: $RECON_DATA_DIR)")
    p.add_argument("--workers", type=int, default=1, help="worker processes to supervise")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("worker", help="an RQ worker on $REDIS_URL")
    p.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    p.add_argument(
        "--max-jobs",
        type=int,
        default=_env_int("RECON_WORKER_MAX_JOBS"),
        help="exit after this many jobs (default: $RECON_WORKER_MAX_JOBS, else never)",
    )
    p.add_argument(
        "--max-memory-mb",
        type=float,
        default=_env_int("RECON_WORKER_MAX_MEMORY_MB"),
        help="exit after a job that took the peak memory past this (default: "
        "$RECON_WORKER_MAX_MEMORY_MB, else never)",
    )
    p.add_argument(
        "--device",
        choices=["auto", "cpu", "gpu"],
        default=os.environ.get("RECON_WORKER_DEVICE", "auto"),
        help="gpu also serves jobs that ask for a GPU; auto: gpu when JAX finds one",
    )
    p.set_defaults(func=cmd_worker)

    for name, func, helptext in [
        ("submit", cmd_submit, "POST a capture"),
        ("status", cmd_status, "a job's status"),
        ("wait", cmd_wait, "a progress bar until one job, or every matching job, ends"),
        ("fetch", cmd_fetch, "download a job's outputs"),
        ("list", cmd_list, "the jobs matching a filter"),
        ("cancel", cmd_cancel, "cancel a job"),
        ("finish", cmd_finish, "stop a running job now and keep what it has reached"),
        ("reprocess", cmd_reprocess, "run a new spec on every matching job's stored inputs"),
        ("report", cmd_report, "one table of the matching jobs' report.json files"),
    ]:
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--url", default=DEFAULT_URL, help="service URL (default: $RECON_URL)")
        if name == "submit":
            p.add_argument("spec")
            _add_input_arguments(p)
            p.add_argument("--tag", action="append", default=[], help="a tag for the job")
            p.add_argument("--idempotency-key", help="a retried submit returns the first job")
        elif name in ("status", "fetch", "cancel", "finish"):
            p.add_argument("job_id")
        if name in ("wait", "list", "reprocess", "report"):
            if name == "wait":
                p.add_argument("job_id", nargs="*", help="jobs to wait for (else: the filter)")
            if name == "reprocess":
                p.add_argument("spec", help="the new job spec JSON file")
                p.add_argument(
                    "--new-tag", action="append", default=[], help="tags of the new jobs"
                )
            p.add_argument("--state", help="filter: QUEUED, RUNNING, COMPLETE, ...")
            p.add_argument("--system", help="filter: the sensing system")
            p.add_argument("--tag", help="filter: jobs carrying this tag")
            p.add_argument("--since", help="filter: created at or after this ISO time")
        if name == "report":
            p.add_argument("--format", choices=["markdown", "csv"], default="markdown")
            p.add_argument("--out", help="write the table here (default: stdout)")
            p.add_argument(
                "--provenance",
                action="store_true",
                help="add where each result came from: commit, versions, device, host, inputs",
            )
        if name == "wait":
            p.add_argument("--timeout", type=float, default=3600.0)
        if name == "fetch":
            p.add_argument("--out", required=True)
            p.add_argument("--name", action="append", default=[])
        p.set_defaults(func=func)

    p = sub.add_parser("keys", help="API keys for the service")
    keys = p.add_subparsers(dest="keys_command", required=True)
    k = keys.add_parser("add", help="make a key for NAME; print it once, store its hash")
    k.add_argument("name")
    k.add_argument("--file", help="the keys file (default: $RECON_API_KEYS_FILE)")
    k.set_defaults(func=cmd_keys_add)

    p = sub.add_parser("demo", help="serve, submit a simulated capture, fetch, stop")
    p.add_argument("--out", default="demo-output")
    p.add_argument(
        "--stay", action="store_true", help="keep the service and its dashboard up until Ctrl-C"
    )
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
