"""`recon`: run the engine locally, serve the API, run a worker, or drive a running service."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

DEFAULT_URL = os.environ.get("RECON_URL", "http://127.0.0.1:8000")


def _parse_inputs(pairs: list[str]) -> dict[str, Path]:
    inputs = {}
    for pair in pairs:
        role, sep, path = pair.partition("=")
        if not sep or not role or not path:
            raise SystemExit(f"--input takes ROLE=PATH, got {pair!r}")
        inputs[role] = Path(path)
    return inputs


def cmd_run(args: argparse.Namespace) -> int:
    from api_schemas import InputProblem, parse_spec
    from workers.pipeline import run_files

    try:
        spec = parse_spec(Path(args.spec).read_text())
        from api_schemas.inputs import check_role_names

        inputs = _parse_inputs(args.input)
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
    print(json.dumps(summary, indent=2))
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from recon_cli.serve import serve

    return serve(args.host, args.port, Path(args.data_dir) if args.data_dir else None)


def cmd_worker(args: argparse.Namespace) -> int:
    from workers.worker import run_worker

    run_worker(burst=args.burst)
    return 0


def _client(args: argparse.Namespace):
    from recon_cli.client import Client

    return Client(args.url)


def cmd_submit(args: argparse.Namespace) -> int:
    status = _client(args).submit(
        json.loads(Path(args.spec).read_text()), _parse_inputs(args.input)
    )
    print(json.dumps(status, indent=2))
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    print(json.dumps(_client(args).status(args.job_id), indent=2))
    return 0


def cmd_wait(args: argparse.Namespace) -> int:
    status = _client(args).wait(args.job_id, timeout_s=args.timeout)
    print(json.dumps(status, indent=2))
    return 0 if status["state"] == "COMPLETE" else 1


def cmd_fetch(args: argparse.Namespace) -> int:
    for path in _client(args).fetch(args.job_id, args.out, args.name or None):
        print(path)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from recon_cli.demo import demo

    return demo(Path(args.out))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="recon", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="reconstruct in this process; write a job's outputs to --out")
    p.add_argument("spec", help="job spec JSON file")
    p.add_argument("--input", action="append", default=[], metavar="ROLE=PATH")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("serve", help="the API plus one worker; a private Redis if no REDIS_URL")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--data-dir", default=None, help="artifact store (default: $RECON_DATA_DIR)")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("worker", help="an RQ worker on $REDIS_URL")
    p.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    p.set_defaults(func=cmd_worker)

    for name, func, helptext in [
        ("submit", cmd_submit, "POST a capture"),
        ("status", cmd_status, "a job's status"),
        ("wait", cmd_wait, "poll a job until it ends"),
        ("fetch", cmd_fetch, "download a job's outputs"),
    ]:
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--url", default=DEFAULT_URL, help="service URL (default: $RECON_URL)")
        if name == "submit":
            p.add_argument("spec")
            p.add_argument("--input", action="append", default=[], metavar="ROLE=PATH")
        else:
            p.add_argument("job_id")
        if name == "wait":
            p.add_argument("--timeout", type=float, default=3600.0)
        if name == "fetch":
            p.add_argument("--out", required=True)
            p.add_argument("--name", action="append", default=[])
        p.set_defaults(func=func)

    p = sub.add_parser("demo", help="serve, submit a simulated capture, fetch, stop")
    p.add_argument("--out", default="demo-output")
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
