"""Fig. 2D-E: effective diffusivity D_eff (log scale, with the fluid threshold) and MSD exponent
beta against K_adh / K_s across runs."""
from tissue_plots import manifest, parse, plt, save, table

a = parse(__doc__, "deff.png")
rows = []
for run in a.runs:
    p = manifest(run)["params"]
    d = table(run, "diffusivity")
    rows.append((p["k_adh"] / p["k_s"], d["d_eff"][0], d["beta"][0], d["fluid_threshold"][0]))
rows.sort()
x = [r[0] for r in rows]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3.5))
ax1.semilogy(x, [max(r[1], 1e-8) for r in rows], "o-")
ax1.axhline(rows[0][3], ls="--", color="grey", label="fluid threshold")
ax1.set_xlabel("K_adh / K_s")
ax1.set_ylabel("D_eff")
ax1.legend(fontsize=7)
ax2.plot(x, [r[2] for r in rows], "s-")
ax2.axhline(1.0, ls=":", color="grey")
ax2.set_xlabel("K_adh / K_s")
ax2.set_ylabel("MSD exponent beta")
for ax in (ax1, ax2):
    if min(x) > 0:
        ax.set_xscale("log")
save(fig, a.out)
