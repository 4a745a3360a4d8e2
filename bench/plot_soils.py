"""Plot the soil models of Table 1/Table 3 and the exact Example 1 profiles: docs/img/soils.png.

Run: ``.venv/bin/python bench/plot_soils.py [-o docs/img/soils.png]``
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sphpetsc.analysis import analytic
from sphpetsc.scene import soils  # noqa: E402

TABLE1 = {
    "Ex. 2-3": dict(S_sat=1.0, S_res=0.0625, g_a=3.383, g_n=1.3774, g_l=1.25),
    "Ex. 4": dict(S_sat=1.0, S_res=0.02, g_a=2.24, g_n=2.286, g_l=0.0),
    "Ex. 5": dict(S_sat=1.0, S_res=0.02, g_a=0.224, g_n=2.286, g_l=0.0),
    "Ex. 6": dict(S_sat=1.0, S_res=0.0623, g_a=3.73, g_n=1.96, g_l=2.25),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("-o", "--output", type=Path, default=Path("docs/img/soils.png"))
    args = parser.parse_args()

    suction = np.logspace(-3, 3, 400)
    models = {
        f"VGM {k}": soils.from_name("van_genuchten_mualem", **p) for k, p in TABLE1.items()
    }
    models["Gardner Ex. 1"] = soils.from_name("gardner", alpha=2.0, S_sat=1.0, S_res=0.23)

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for label, soil in models.items():
        state = soil.state(-suction)
        axes[0].semilogx(suction, state.saturation, label=label)
        axes[1].loglog(suction, np.maximum(state.relative_permeability, 1e-16), label=label)
    axes[0].set(xlabel="suction -h (m)", ylabel="S_r", title="Retention, eqs. (31), (75)")
    axes[1].set(xlabel="suction -h (m)", ylabel="k_r", title="Rel. permeability, eqs. (32), (75)")
    axes[1].set_ylim(1e-16, 2.0)
    axes[0].legend(fontsize=8)

    z = np.linspace(0.0, 3.0, 301)
    times = [0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0]
    for case, style in (("infiltration", "-"), ("evaporation", "--")):
        psi = analytic.example1_pressure_head(z[:, None], np.array(times)[None, :], case=case)
        for j, t in enumerate(times):
            axes[2].plot(psi[:, j], z, style, color=plt.cm.viridis(j / len(times)),
                         label=f"t = {t:g} d" if case == "infiltration" else None)  # fmt: skip
    axes[2].set(xlabel="pressure head h (m)", ylabel="z (m)",
                title="Ex. 1 exact: infiltration -, evaporation --")  # fmt: skip
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
