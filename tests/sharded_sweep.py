"""Run by test_sweep.py in a fresh process: 4 forced CPU devices, JAX defaults (float32).

Prints JSON: the dtype, the devices used, and whether the sharded and the one-device sweep are
equal; saves the sweep to argv[2], and (if given) a SCARA sweep (argv[3]) to argv[4] (test_sweep compares
both with float64 sweeps).
"""

import os, sys, json
# LLVM at its default level here (not the suite's -O0): at -O0 the sharded and the one-device
# programs round differently (seen: "same" false), at -O2 they agree bit for bit.
# (jaxlib 0.11 has no fusion emitters' flag, and XLA aborts on a flag it does not know.)
import importlib.metadata
_old = tuple(int(x) for x in importlib.metadata.version("jaxlib").split(".")[:2]) < (0, 11)
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4" + (" --xla_cpu_use_fusion_emitters=false" if _old else "")
import jax
import numpy as np
import dtl_jax
assert len(jax.devices()) == 4
lay = dtl_jax.load_layout(sys.argv[1])
lam = np.linspace(-2, 2, 301)
kw = dict(offsets=np.linspace(0.6, 1.8, 7), lam=lam, directions=[[1, 0, 0], [0.6, 0.8, 0]], chunk_points=3 * 301)
a = dtl_jax.sweep(lay, **kw)                              # 14 lines over 4 devices: padded chunks
# The same per-device chunk (2 lines: 14 lines in 2 balanced chunks of 8 over 4 devices), so the
# same compiled computation per device: equal bit for bit.
b = dtl_jax.sweep(lay, devices=jax.devices()[:1], **(kw | {"chunk_points": 2 * 301}))
out = {"dtype": str(a.eps.dtype), "devices": a.meta["devices"],
       "same": all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("eps", "vmin", "binding", "in_gtl"))}
a.save(sys.argv[2])
# The shipped SCARA on random lines (seed 0; yaw within 1.2 rad, so the layout's normal stays
# usable), one device: saved to argv[4] for the same comparison.
if len(sys.argv) > 4:
    scara = dtl_jax.load_layout(sys.argv[3])
    rng = np.random.default_rng(0)
    psi = rng.uniform(-1.2, 1.2, 2)
    dtl_jax.sweep(scara, offsets=rng.uniform(-0.7, 0.7, 6), lam=np.linspace(*dtl_jax.search_range(scara), 301),
                  directions=np.stack([-np.sin(psi), np.cos(psi), 0 * psi], 1), devices=jax.devices()[:1], chunk_points=3 * 301).save(sys.argv[4])
print(json.dumps(out))
