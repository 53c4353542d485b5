"""Fig. 5C: the non-Gaussian parameter alpha2 against lag time, in two panels on the same axes so
that neither hides the other: averaged over time origins (left; over the lags with at least
their own length of origins, the first half, solid, and beyond it dotted), and from the single
reference time t0 as the paper (right; with few cells it is noisy at long lags), with the peak
dt* of the one from t0 marked. The lag axis is in the model's time units (steps x dt)."""
from tissue_plots import label, parse, plt, save, table

a = parse(__doc__, "alpha2.png")
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 4), sharex=True, sharey=True)
for run in a.runs:
    m = table(run, "msd")
    half = m["lag_time"].max() / 2
    first = m.filter(m["lag_time"] <= half)
    rest = m.filter(m["lag_time"] >= first["lag_time"].max())
    line = left.semilogx(first["lag_time"], first["alpha2"], lw=1.4, label=label(run))[0]
    left.semilogx(rest["lag_time"], rest["alpha2"], ":", color=line.get_color(), lw=1.0)
    right.semilogx(m["lag_time"], m["alpha2_t0"], color=line.get_color(), lw=0.7)
    star = table(run, "diffusivity")["dt_star_steps"][0]
    if star is not None:
        t = m.filter(m["lag_steps"] == star)["lag_time"]
        if len(t):
            right.axvline(t[0], color=line.get_color(), ls=":", lw=0.8)
left.set_title("averaged over time origins (dotted: beyond half the longest lag)", fontsize=8)
right.set_title("from t0 (the paper's); dotted lines: its peak dt*", fontsize=8)
for ax in (left, right):
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xlabel("lag time (model time units: steps x dt)")
left.set_ylabel("alpha2")
left.legend(fontsize=7)
save(fig, a.out)
