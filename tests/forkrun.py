"""Run ``python -m flywheel_mj ARGV`` for many inputs, each in its own process, forked from
one process that imported the package and its commands once.

Each input still gets a process of its own: its own exit code, stdout and stderr (files
descriptors 1 and 2, so a traceback printed by the interpreter is caught too), signal
handlers, working folder and MuJoCo state. What the child inherits beyond a fresh
``python -m flywheel_mj`` is only the loaded modules, and importing the package has no
side effects (`flywheel_mj` sets nothing on import). Forking saves the interpreter's start
and the imports, about 0.3 s of CPU per input.

Protocol: one JSON object per line on stdin, ``{"argv": [...], "cwd": "..."}``; one per line
on stdout, ``{"code": int, "stdout": str, "stderr": str}``, in the same order.
"""

import importlib
import json
import os
import runpy
import sys
import tempfile

import flywheel_mj.cli as cli

for name in cli.COMMAND_MODULES + ("flywheel_mj.driver", "flywheel_mj.config"):
    importlib.import_module(name)


def run_one(argv: list, cwd: str) -> dict:
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        pid = os.fork()
        if pid == 0:                                     # the child: python -m flywheel_mj ARGV
            code = 70
            try:
                os.chdir(cwd)
                os.dup2(out.fileno(), 1)
                os.dup2(err.fileno(), 2)
                sys.argv = ["flywheel_mj", *argv]
                runpy.run_module("flywheel_mj", run_name="__main__", alter_sys=True)
                code = 0
            except SystemExit as stop:
                code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
            except BaseException:
                import traceback
                traceback.print_exc()
                code = 1
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        texts = []
        for f in (out, err):
            f.seek(0)
            texts.append(f.read().decode("utf-8", "replace"))
    return {"code": os.waitstatus_to_exitcode(status), "stdout": texts[0], "stderr": texts[1]}


def main() -> None:
    for line in sys.stdin:
        job = json.loads(line)
        print(json.dumps(run_one(job["argv"], job["cwd"])), flush=True)


if __name__ == "__main__":
    main()
