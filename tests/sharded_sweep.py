"""Run by test_sweep.py in a fresh process: 4 forced CPU devices, JAX defaults (float32).

Prints JSON: the dtype, the devices used, and whether the sharded and the one-device sweep are
equal; saves the sweep to argv[2] (test_sweep compares it with a float64 sweep).
"""

import os, sys, json
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=0"
import jax
import numpy as np
import dtl_jax
assert len(jax.devices()) == 4
lay = dtl_jax.load_layout(sys.argv[1])
lam = np.linspace(-2, 2, 301)
kw = dict(offsets=np.linspace(0.6, 1.8, 7), lam=lam, directions=[[1, 0, 0], [0.6, 0.8, 0]], chunk_points=3 * 301)
a = dtl_jax.sweep(lay, **kw)                              # 14 lines over 4 devices: padded chunks
b = dtl_jax.sweep(lay, devices=jax.devices()[:1], **kw)
out = {"dtype": str(a.eps.dtype), "devices": a.meta["devices"],
       "same": all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("eps", "vmin", "binding", "in_gtl"))}
a.save(sys.argv[2])
print(json.dumps(out))
