"""Fig. 4I: distribution of the cell shape index P(S) over the analysis window, with the mean
and the regular-hexagon value 3.7224 marked."""
from tissue_plots import parse, plt, save, table, label

a = parse(__doc__, "shape.png")
fig, ax = plt.subplots(figsize=(5, 4))
support = [float("inf"), float("-inf")]
for run in a.runs:
    h = table(run, "histograms")
    h = h.filter(h["quantity"] == "shape_index")
    x = 0.5 * (h["low"] + h["high"])
    # The histogram's fixed range is wider than any tissue's: draw where the density is.
    seen = x.filter(h["density"] > 1e-3 * h["density"].max())
    if len(seen):
        support = [min(support[0], seen.min()), max(support[1], seen.max())]
    line = ax.plot(x, h["density"], label=label(run))[0]
    ax.axvline(table(run, "shape")["mean_shape_index"][0], color=line.get_color(), ls=":")
ax.axvline(3.7224, color="grey", ls="--", lw=0.8, label="hexagon 3.7224")
if support[0] < support[1]:
    pad = 0.05 * (support[1] - support[0])
    ax.set_xlim(min(support[0], 3.7224) - pad, max(support[1], 3.7224) + pad)
ax.set_xlabel("shape index S")
ax.set_ylabel("P(S)")
ax.legend(fontsize=7)
save(fig, a.out)
