"""Test-session setup: the fast XLA:CPU flags (rzjax.xla_cpu), set before JAX starts.

Subprocesses the tests start (notebook kernels, multi-device runs) inherit them.
"""

from rzjax import xla_cpu

xla_cpu.configure()
