"""Compiler options for the one-shot solves (trim, linearisation).

A trim or a linearisation runs once per flight condition and takes about 10 ms; compiling it takes
seconds, and is the whole cold start of a first ``hafc simulate`` on a new condition. Their XLA
programs are therefore compiled without LLVM's backend optimisation
(``xla_backend_optimization_level = 0``): measured 12.0 s instead of 15.2 s of CPU for the trim's
lowering and compile, 7.4 s instead of 9.2 s for the linearisation's (by hand, the 2-core
machine shared, load ~8; docs/benchmarks.md, "Cold start"), with the same trims to the last bit
or two (NASA's trim and linmodel are still matched by tests/test_aircraft_trim_linearize.py).
The closed loop, which runs millions of steps, is compiled with the defaults.
"""

ONE_SHOT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}
