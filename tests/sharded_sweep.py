"""Run by test_sweep.py in a fresh process: 4 forced CPU devices, JAX defaults (float32).

Prints JSON: the dtype, the devices used, whether the sharded and the one-device sweep are equal,
and how the sweep compares with speed_profile on one of its lines; saves the sweep to argv[2].
"""

import os, sys, json
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4 --xla_cpu_use_fusion_emitters=false"
import jax
import numpy as np
import dtl_jax
assert len(jax.devices()) == 4
lay = dtl_jax.load_layout(sys.argv[1])
lam = np.linspace(-2, 2, 301)
kw = dict(offsets=np.linspace(0.6, 1.8, 7), lam=lam, directions=[[1, 0, 0], [0.6, 0.8, 0]], chunk_points=3 * 301)
a = dtl_jax.sweep(lay, **kw)                              # 14 lines over 4 devices: padded chunks
b = dtl_jax.sweep(lay, devices=jax.devices()[:1], **kw)
p = dtl_jax.speed_profile(lay.with_conveyor(offset=1.2, direction=(0.6, 0.8, 0.0), normal=tuple(map(float, a.normals[1]))), lam)
out = {"dtype": str(a.eps.dtype), "devices": a.meta["devices"],
       "same": all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("eps", "vmin", "binding", "in_gtl")),
       "profile_gtl": bool(np.array_equal(a.in_gtl[0, 1, 3], p.in_gtl)),
       "profile_rel": float(np.max(np.abs(a.vbar[0, 1, 3] - p.vbar) / p.vbar.max())),
       "profile_binding": bool(np.mean(a.binding[0, 1, 3] == p.binding) > 0.99)}
a.save(sys.argv[2])
print(json.dumps(out))
