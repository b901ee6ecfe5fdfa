"""`lab` command line: serve | list | run | check (the contract in DESIGN.md).

Bad input exits 2 with one line on stderr naming the field and what is allowed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lab.exceptions import LabError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        self.exit(2, f"lab: error: {message} (see lab {self.prog.split()[-1]} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="lab", description="Torque Lab: motion control with torque inputs (Modern Robotics 11.4).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("serve", help="start the browser lab")
    s.add_argument("lesson", nargs="?", default=None, help="lesson id or TOML file to open first (default: lesson 1)")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (0.0.0.0 for a classroom)")
    s.add_argument("--port", type=int, default=8080)
    s.add_argument("--lessons-dir", type=Path, default=None)
    s.add_argument("--lite", action="store_true", help="no shadows or environment map (weak laptops, tests)")

    ls = sub.add_parser("list", help="id and title of each lesson")
    ls.add_argument("--lessons-dir", type=Path, default=None)

    r = sub.add_parser("run", help="run a lesson headless and print its metrics")
    r.add_argument("lesson", help="lesson id or path to a TOML preset")
    r.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset field, e.g. controller.kp=20 (repeatable)",
    )
    r.add_argument("--variant", default=None, help="run only this variant of the lesson")
    r.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    r.add_argument("--csv", type=Path, default=None, metavar="FILE", help="write the time series as CSV")
    r.add_argument("--lessons-dir", type=Path, default=None)

    c = sub.add_parser("check", help="run lessons' expectations; exit 1 if any fails")
    c.add_argument("lessons", nargs="*", help="lesson ids or TOML files (default: all)")
    c.add_argument("--lessons-dir", type=Path, default=None)
    return p


def _print_metrics(lesson_id: str, name: str, m: dict) -> None:
    keys = [
        "diverged",
        "t_diverged",
        "steady_state_error",
        "overshoot",
        "settling_time",
        "rms_error",
        "max_error",
        "effort",
        "lyapunov_max_increase",
        "zeta",
        "omega_n",
        "predicted_overshoot",
        "predicted_settling_time",
        "predicted_steady_state_error",
        "ki_bound",
        "ki_crossing",
        "position_error_final",
        "position_error_rms",
        "rotation_error_final",
        "rotation_error_rms",
        "notice",
        "diverge_hint",
    ]
    print(f"{lesson_id} [{name}]")
    for k in keys:
        v = m.get(k)
        if v is None and k not in ("diverged",):
            continue
        if isinstance(v, list):
            v = "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        elif isinstance(v, float):
            v = f"{v:.4g}"
        print(f"  {k:30s} {v}")


def cmd_list(args) -> int:
    from lab.lessons import list_lessons

    for lesson in list_lessons(args.lessons_dir):
        print(f"{lesson.id:24s} {lesson.title}")
    return 0


def cmd_run(args) -> int:
    from lab.lessons import load_lesson, parse_settings
    from lab.runner import csv_text, run_all, run_one, to_json

    lesson = load_lesson(args.lesson, args.lessons_dir)
    settings = parse_settings(args.settings)
    if settings:
        lesson = lesson.apply(settings)
    if args.variant is not None:
        runs = {args.variant: run_one(lesson, args.variant)}
        out = to_json(lesson, runs, only=args.variant)
        chosen = runs[args.variant]
    else:
        runs = run_all(lesson)
        out = to_json(lesson, runs)
        chosen = runs["base"]
    if args.csv is not None:
        try:
            args.csv.write_text(csv_text(chosen.log))
        except OSError as exc:
            raise LabError(f"--csv: cannot write {args.csv} ({exc.strerror})") from None
    if args.json:
        print(json.dumps(out))
    else:
        for name, r in runs.items():
            _print_metrics(lesson.id, name, to_json(lesson, {name: r}, only=name))
    return 0


def cmd_check(args) -> int:
    from lab.lessons import list_lessons, load_lesson
    from lab.runner import check

    lessons = (
        [load_lesson(x, args.lessons_dir) for x in args.lessons] if args.lessons else list_lessons(args.lessons_dir)
    )
    failed = total = 0
    for lesson in lessons:
        for r in check(lesson):
            total += 1
            mark = "PASS" if r.passed else "FAIL"
            measured = f"{r.measured:.4g}" if isinstance(r.measured, float) else r.measured
            print(f"{mark} {r.lesson} [{r.variant}] {r.metric}: expected {r.expected}, measured {measured}")
            failed += not r.passed
    print(f"{total - failed} passed, {failed} failed")
    return 1 if failed else 0


def cmd_serve(args) -> int:
    from lab.app.server import serve

    return serve(lesson=args.lesson, host=args.host, port=args.port, lessons_dir=args.lessons_dir, lite=args.lite)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handler = {"list": cmd_list, "run": cmd_run, "check": cmd_check, "serve": cmd_serve}[args.command]
    try:
        return handler(args)
    except LabError as exc:
        print(f"lab: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `lab run ... | head`
        return 0


if __name__ == "__main__":
    sys.exit(main())
