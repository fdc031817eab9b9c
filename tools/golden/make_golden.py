#!/usr/bin/env python3
"""Golden vectors for sismo-core's tests, computed with scipy.signal.

Run from the repository root:  python3 tools/golden/make_golden.py
Needs numpy and scipy (pip install numpy scipy). The tests read the JSON files it
writes and never need Python. Versions used are recorded in each file.
"""
import json
import os

import mpmath as mp
import numpy as np
import scipy
from scipy import signal

OUT = os.path.join("crates", "sismo-core", "tests", "golden")
META = {"numpy": np.__version__, "scipy": scipy.__version__, "mpmath": mp.__version__,
        "generator": "tools/golden/make_golden.py"}


def cplx(a):
    a = np.asarray(a)
    return {"re": a.real.tolist(), "im": a.imag.tolist()}


def dump(name, obj):
    obj = {"meta": META, **obj}
    with open(os.path.join(OUT, name), "w") as f:
        json.dump(obj, f, indent=None, separators=(",", ":"))
        f.write("\n")


def spectral():
    fs = 1000.0
    rng = np.random.default_rng(20261213)
    n = 6000
    x = rng.standard_normal(n)
    b, a = signal.butter(3, 80.0, fs=fs)
    y = signal.lfilter(b, a, x) + 0.3 * rng.standard_normal(n) + 0.001 * np.arange(n)
    cases = []
    for nperseg, window, noverlap, detrend, scaling in [
        (256, "hann", None, "constant", "density"),
        (255, "flattop", 100, "linear", "spectrum"),
        (512, "boxcar", 0, False, "density"),
        (1024, "hann", 768, "linear", "density"),
    ]:
        kw = dict(fs=fs, window=window, nperseg=nperseg, noverlap=noverlap,
                  detrend=detrend, scaling=scaling)
        f, pxx = signal.welch(x, **kw)
        _, pyy = signal.welch(y, **kw)
        _, pxy = signal.csd(x, y, **kw)
        ckw = {k: v for k, v in kw.items() if k != "scaling"}
        _, cxy = signal.coherence(x, y, **ckw)
        cases.append({
            "nperseg": nperseg, "window": window,
            "noverlap": nperseg // 2 if noverlap is None else noverlap,
            "detrend": detrend if detrend else "none", "scaling": scaling,
            "freqs": f.tolist(), "pxx": pxx.tolist(), "pyy": pyy.tolist(),
            "pxy": cplx(pxy), "coherence": cxy.tolist(),
        })
    dump("spectral.json", {"fs": fs, "x": x.tolist(), "y": y.tolist(), "cases": cases})


def eq25():
    k = -0.00033983
    num = k * np.polymul(np.polymul([1, -8.259, 6.7640], [1, -1.804, 0.9337]), [1, -2.079, 5.371])
    den = np.polymul(np.polymul([1, -1.881, 0.8908], [1, -1.808, 0.9063]), [1, -1.825, 0.9551])
    return num, den


def zoh_exact(cn, cd, fs, freqs):
    """ZOH response to 40 digits: expm of the augmented controllable canonical form.

    scipy's cont2discrete loses digits near DC when the discrete poles cluster at
    z = 1 (ss2tf expands the characteristic polynomial), so the tests also compare
    against this independent reference.
    """
    mp.mp.dps = 40
    n = len(cd) - 1
    a = [mp.mpf(v) / cd[0] for v in cd]
    b = [mp.mpf(0)] * (n + 1 - len(cn)) + [mp.mpf(v) / cd[0] for v in cn]
    d = b[0]
    c = [b[i] - a[i] * d for i in range(1, n + 1)]
    t = mp.mpf(1) / mp.mpf(fs)
    m = mp.zeros(n + 1, n + 1)
    for j in range(n):
        m[0, j] = -a[j + 1] * t
    for i in range(1, n):
        m[i, i - 1] = t
    m[0, n] = t
    e = mp.expm(m)
    ad = e[0:n, 0:n]
    bd = e[0:n, n]
    out = []
    for f in freqs:
        z = mp.exp(2j * mp.pi * mp.mpf(f) / mp.mpf(fs))
        x = mp.lu_solve(z * mp.eye(n) - ad, bd)
        out.append(complex(sum(x[i] * c[i] for i in range(n)) + d))
    return np.array(out)


def tf():
    fs = 1000.0
    num, den = eq25()
    f = np.concatenate([[0.0, 0.1, 0.5], np.linspace(1, 499, 120), [500.0]])
    _, h = signal.freqz(num, den, worN=f, fs=fs)
    freqz_cases = [{"num": num.tolist(), "den": den.tolist(), "fs": fs, "freqs": f.tolist(),
                    "h": cplx(h)}]
    # A continuous model's frequency response.
    cnum = [2.0e4, 3.0e6]
    cden = [1.0, 90.0, 4.0e4, 1.2e6]
    w = 2 * np.pi * np.logspace(-1, 3, 60)
    _, hc = signal.freqs(cnum, cden, worN=w)
    freqs_cases = [{"num": cnum, "den": cden, "freqs": (w / (2 * np.pi)).tolist(), "h": cplx(hc)}]

    c2d = []
    systems = [
        ([1.0], [1.0, 1.0]),                                # first-order lag
        ([4.0e4], [1.0, 2 * 0.05 * 200.0, 4.0e4]),          # lightly damped 2nd order
        ([1.0, 3.0], [1.0, 0.0, 0.0]),                      # double integrator + zero
        ([0.5, 20.0, 300.0], [1.0, 30.0, 900.0, 5000.0]),   # proper with feedthrough
        ((2 * np.pi * 120) ** 2 * np.array([1.0]),
         [1.0, 2 * 0.7 * 2 * np.pi * 120, (2 * np.pi * 120) ** 2]),  # valve model
    ]
    for sfs in (1000.0, 5000.0):
        for cn, cd in systems:
            for method in ("zoh", "bilinear"):
                nd, dd, _ = signal.cont2discrete((cn, cd), 1.0 / sfs, method=method)
                case = {"num": list(map(float, cn)), "den": list(map(float, cd)),
                        "fs": sfs, "method": method, "prewarp_hz": None,
                        "num_d": np.atleast_1d(np.squeeze(nd)).tolist(),
                        "den_d": np.atleast_1d(dd).tolist()}
                if method == "zoh":
                    fe = [0.01, 1.0, 10.0, 100.0, sfs / 4, 0.49 * sfs]
                    if cd[-1] == 0.0:
                        # A pole at z = 1: evaluating (z - 1) in f64 at 0.01 Hz itself
                        # loses ~8 digits (cos w - 1), whatever the coefficients.
                        fe = fe[1:]
                    case["exact_freqs"] = fe
                    case["exact_h"] = cplx(zoh_exact(cn, cd, sfs, fe))
                c2d.append(case)
            # Tustin with prewarp at fp: bilinear with 2*fs replaced by w_p / tan(w_p T/2).
            fp = 32.0
            wp = 2 * np.pi * fp
            fs_w = wp / (2 * np.tan(wp / (2 * sfs)))
            z, p, kk = signal.tf2zpk(cn, cd)
            zd, pd, kd = signal.bilinear_zpk(z, p, kk, fs_w)
            nd, dd = signal.zpk2tf(zd, pd, kd)
            c2d.append({"num": list(map(float, cn)), "den": list(map(float, cd)), "fs": sfs,
                        "method": "bilinear", "prewarp_hz": fp,
                        "num_d": np.atleast_1d(nd).tolist(), "den_d": np.atleast_1d(dd).tolist()})

    rng = np.random.default_rng(7)
    x = rng.standard_normal(400)
    sosfilt_cases = []
    for order, fc, btype in [(4, 50.0, "low"), (6, [2.0, 45.0], "bandpass"), (3, 120.0, "high")]:
        sos = signal.butter(order, fc, btype=btype, fs=fs, output="sos")
        sosfilt_cases.append({"sos": sos.tolist(), "x": x.tolist(),
                              "y": signal.sosfilt(sos, x).tolist()})
    roots = {"num": num.tolist(), "den": den.tolist(),
             "zeros": cplx(np.roots(num)), "poles": cplx(np.roots(den))}
    dump("tf.json", {"freqz": freqz_cases, "freqs": freqs_cases, "c2d": c2d,
                     "sosfilt": sosfilt_cases, "roots": roots})


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    spectral()
    tf()
    print("wrote", OUT)
