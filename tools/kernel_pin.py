"""Training time of the MLP with the pinned CPU kernels (safeinit.core.portable) and without.

Trains the paper-size network of N = 6 (30 features, 20 hidden units, 8000 training rows, 60
epochs, batch 128, one thread) on synthetic data, ``--repeat`` times in a fresh interpreter per
mode: pinned (``safeinit.core.portable.portable_environment()``) and native
(``SAFEINIT_NATIVE_KERNELS=1``: this CPU's fastest ATen kernels). Prints the machine, then min
and median seconds.

    python tools/kernel_pin.py [--repeat 3]
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _machine import machine_line  # noqa: E402  (benchmarks/_machine.py)

PINNED = ("ATEN_CPU_CAPABILITY", "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE",
          "NUMBA_DISABLE_INTEL_SVML", "SAFEINIT_NATIVE_KERNELS")

TRAIN = """
import sys, time, numpy as np, torch
from safeinit.models import TorchMLPClassifier
rng = np.random.default_rng(0)
X = rng.normal(size=(8000, 30))
y = (X[:, 0] + 0.5 * X[:, 1] * X[:, 2] + rng.normal(size=8000) > 0).astype(float)
times = []
for _ in range(int(sys.argv[1])):
    start = time.perf_counter()
    TorchMLPClassifier(hidden_units=20, epochs=60, batch_size=128, random_state=3).fit(X, y)
    times.append(time.perf_counter() - start)
times.sort()
print(torch.backends.cpu.get_cpu_capability(), f"{times[0]:.2f}", f"{times[len(times) // 2]:.2f}")
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(machine_line())
    for mode, extra in (("pinned", {}), ("native", {"SAFEINIT_NATIVE_KERNELS": "1"})):
        env = {k: v for k, v in os.environ.items() if k not in PINNED}
        env.update(extra)
        out = subprocess.run([sys.executable, "-c", TRAIN, str(args.repeat)], env=env,
                             check=True, capture_output=True, text=True).stdout.split()
        print(f"{mode:7s} capability {out[0]:8s} train min {out[1]} s, median {out[2]} s")


if __name__ == "__main__":
    main()
