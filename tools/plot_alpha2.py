"""Fig. 5C: the non-Gaussian parameter alpha2 against lag time (from t0, as the paper, and
averaged over origins, dashed and bold), with the peak dt* of the one from t0 marked."""
from tissue_plots import parse, plt, save, table, label

a = parse(__doc__, "alpha2.png")
fig, ax = plt.subplots(figsize=(5, 4))
for run in a.runs:
    m = table(run, "msd")
    # From t0 thin and faint: with few cells it is noisy and would hide the origin average.
    line = ax.semilogx(m["lag_time"], m["alpha2_t0"], lw=0.6, alpha=0.5)[0]
    ax.semilogx(m["lag_time"], m["alpha2"], "--", color=line.get_color(), lw=1.6,
                label=label(run))
    star = table(run, "diffusivity")["dt_star_steps"][0]
    if star is not None:
        t = m.filter(m["lag_steps"] == star)["lag_time"]
        if len(t):
            ax.axvline(t[0], color=line.get_color(), ls=":", lw=0.8)
ax.plot([], [], "k-", lw=0.6, alpha=0.5, label="from t0 (the paper's)")
ax.plot([], [], "k--", lw=1.6, label="averaged over origins")
ax.set_xlabel("lag time")
ax.set_ylabel("alpha2")
ax.legend(fontsize=7)
save(fig, a.out)
