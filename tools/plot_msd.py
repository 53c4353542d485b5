"""Fig. 2A: MSD / (4 D0) against lag time, log-log, for one or more runs (solid: averaged over
time origins; dashed: from the single reference time t0, as the paper), with the t and t^2
guides."""
from tissue_plots import parse, plt, save, table, label

a = parse(__doc__, "msd.png")
fig, ax = plt.subplots(figsize=(5, 4))
for run in a.runs:
    m = table(run, "msd").filter(table(run, "msd")["msd"] > 0)
    d0 = table(run, "diffusivity")["d0"][0]
    line = ax.loglog(m["lag_time"], m["msd"] / (4 * d0), label=label(run))[0]
    ax.loglog(m["lag_time"], m["msd_t0"] / (4 * d0), "--", color=line.get_color(), lw=0.8)
t = m["lag_time"]
ax.loglog(t, t * 1.0, ":", color="grey", label="slope 1")
ax.set_xlabel("lag time")
ax.set_ylabel("MSD / 4 D0")
ax.legend(fontsize=7)
save(fig, a.out)
