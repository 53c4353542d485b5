"""Fig. 5C: the non-Gaussian parameter alpha2 against lag time (from t0, as the paper, and
averaged over origins), with the peak dt* marked."""
from tissue_plots import parse, plt, save, table, label

a = parse(__doc__, "alpha2.png")
fig, ax = plt.subplots(figsize=(5, 4))
for run in a.runs:
    m = table(run, "msd")
    line = ax.semilogx(m["lag_time"], m["alpha2_t0"], label=label(run))[0]
    ax.semilogx(m["lag_time"], m["alpha2"], "--", color=line.get_color(), lw=0.8)
    star = table(run, "diffusivity")["dt_star_steps"][0]
    if star is not None:
        t = m.filter(m["lag_steps"] == star)["lag_time"]
        if len(t):
            ax.axvline(t[0], color=line.get_color(), ls=":", lw=0.8)
ax.set_xlabel("lag time")
ax.set_ylabel("alpha2")
ax.legend(fontsize=7)
save(fig, a.out)
