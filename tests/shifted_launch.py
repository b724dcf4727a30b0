"""``python shifted_launch.py -m MODULE ARGS...`` or ``python shifted_launch.py SCRIPT ARGS...``:
runs the module or script as ``python`` would, with the Operon fits' seeds shifted by
``MBRL_SYMBOLIC_TEST_FIT_SEED_SHIFT`` (see fit_seed_shift.py). Only tests under ``--fit-seed-shift``
start processes through this file; it adds no hook to the package or to the interpreter."""
import os
import runpy
import sys

import fit_seed_shift  # this file's folder is sys.path[0]

fit_seed_shift.apply(fit_seed_shift.shift())
# The run gets the sys.path that `python -m MODULE` (the working folder first) or `python SCRIPT`
# (the script's folder first) would have given it, not this file's folder.
del sys.path[0]
if sys.argv[1] == "-m":
    module = sys.argv[2]
    sys.argv = [sys.argv[2], *sys.argv[3:]]  # runpy puts the module's file name in sys.argv[0]
    sys.path.insert(0, os.getcwd())
    runpy.run_module(module, run_name="__main__", alter_sys=True)
else:
    script = os.path.abspath(sys.argv[1])
    sys.argv = sys.argv[1:]
    sys.path.insert(0, os.path.dirname(script))
    runpy.run_path(script, run_name="__main__")
