"""Instrument one adaptive run around its worst error (or AT=t_s), every STEP ms.

usage: [AT=t] [STEP=n] PYTHONPATH=. python bench/adaptive_inspect.py SCENARIO SEED 'k=v,...' WINDOW_S
prints x_d, x_true, x_hat, e, v_true, u, preload factor, z0-hat, s0-hat, z_true, F_f, drive force.
"""
import sys, numpy as np
sys.path.insert(0, __import__("os").path.dirname(__file__))
import controller.laws.adaptive as A
from adaptive_tails import SCEN, parse
from daq.config import load_bench_config
from daq.sim.params import load_params, scaled_friction, with_drift
from daq.sim.plant import make_plant
from controller.laws.adaptive import scaled_start
from controller.setup import load_named_profile, make_loop
from controller.simulate import run_offline
from controller.tuning import load_tuning

rec = []
_orig = A.preload_sign
def spy(*a, **k):
    r = _orig(*a, **k); rec.append(r[0]); return r
A.preload_sign = spy

scen, seed = sys.argv[1], int(sys.argv[2]); over = parse(sys.argv[3] if len(sys.argv) > 3 else "")
win = float(sys.argv[4]) if len(sys.argv) > 4 else 0.03
s = SCEN[scen]; params = load_params(None)
if "fs" in s:
    f = s["fs"]; params = scaled_friction(params, fs=f, fc=f, sigma0=f, sigma1=f, sigma2=f)
if "drift" in s:
    sc, t0, t1 = s["drift"]; params = with_drift(params, fs_scale=sc, fc_scale=sc, t_start_s=t0, t_end_s=t1)
tuning = load_tuning(); ad = tuning.adaptive._replace(**over)
if s.get("start_scale", 1.0) != 1.0: ad = scaled_start(ad, s["start_scale"])
tuning = tuning._replace(adaptive=ad)
loop = make_loop("adaptive", load_named_profile("paper_sine_random_phase", seed, 40.0), tuning, "main_stage")
T = run_offline(loop, make_plant(params, seed=seed, fidelity="main_stage"), load_bench_config(None))
st, tr, sa = T.state, T.truth, T.sample
n = len(st)
# align: state rows correspond to samples answered when enabled; truth at same stamps
tr = tr.set_index("stamp_ns"); st = st.set_index("stamp_ns")
j = st.join(tr, how="left")
j["pre"] = rec[:len(j)]
t = (j.index.values - j.index.values[0]) * 1e-9
xt = j["position_m"].values; xd = j["x_ref"].values if "x_ref" in j else None
print(list(st.columns))
xd = j["x_ref_m"].values
e = xt - xd
mask = t >= 2.0
k = np.argmax(np.abs(e) * mask)
print(f"worst |e| {abs(e[k])*1e6:.2f} um at t={t[k]:.4f}  x_d={xd[k]*1e6:.1f} um")
# also list all crossings with max|e| in +-50 ms
zc = np.where((np.sign(xd[1:]) != np.sign(xd[:-1])) & mask[1:])[0]
for c in zc:
    sl = slice(max(c - 50, 0), c + 80)
    print(f" crossing t={t[c]:.4f} dir={'+' if xd[c+1]>xd[c] else '-'} max|e| around {np.max(np.abs(e[sl]))*1e6:6.2f} um")
# print window around worst crossing
c0 = zc[np.argmin(np.abs(zc - k))] if len(zc) and np.min(np.abs(zc-k)) < 100 else k
import os
if os.environ.get("AT"): c0 = int(np.argmin(np.abs(t - float(os.environ["AT"]))))
lo, hi = c0 - int(win * 1000 * 0.5), c0 + int(win * 1000)
print(" t_ms(rel)  x_d_um  x_true_um  x_hat_um   e_um  v_true_mm/s  u_N    pre    z0hat_um  s0hat/1e6  z_true_um  F_f_N  Fdrive")
step = int(os.environ.get("STEP", "1"))
for i in range(lo, hi, step):
    print(f"{(t[i]-t[c0])*1e3:7.1f} {xd[i]*1e6:8.2f} {xt[i]*1e6:9.2f} {j['x_hat_m'].values[i]*1e6:8.2f} {e[i]*1e6:7.2f} "
          f"{j['velocity_m_s'].values[i]*1e3:8.3f} {j['force_n'].values[i]:8.2f} {j['pre'].values[i]:6.3f} "
          f"{j['z0_hat_m'].values[i]*1e6:8.3f} {j['sigma0_hat_n_m'].values[i]/1e6:7.4f} {j['bristle_z_m'].values[i]*1e6:8.3f} "
          f"{j['friction_n'].values[i]:7.2f} {j['drive_force_n'].values[i]:7.2f}")
