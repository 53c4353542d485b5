"""Fig. 5H-I: distributions of the 1D centre displacements at dt* (left, raw) and scaled by the
diffusion length sqrt(2 Dbar dt*) (right), log scale, with the Gaussian fits (dotted) and the
exponential tail fits (dashed); the master curve exp(-|x|)/2 on the right."""
import numpy as np

from tissue_plots import parse, plt, save, table, label

a = parse(__doc__, "displacements.png")
fig, axes = plt.subplots(1, 2, figsize=(9, 4))
lowest = [float("inf")] * 2
for run in a.runs:
    d = table(run, "displacements")
    for i, (ax, kind) in enumerate(zip(axes, ["raw", "scaled"])):
        k = d.filter(d["kind"] == kind)
        if k.height == 0:
            continue
        x = 0.5 * (k["low"] + k["high"])
        keep = k["density"] > 0
        lowest[i] = min(lowest[i], k["density"].filter(keep).min())
        name = f"{label(run)}, dt*={k['lag_steps'][0]:.2g} steps"
        line = ax.semilogy(x.filter(keep), k["density"].filter(keep), ".", label=name)[0]
        ax.semilogy(x, k["gaussian"], ":", color=line.get_color(), lw=0.8)
        tail = k["exponential_tail"]
        ax.semilogy(x, tail, "--", color=line.get_color(), lw=0.8)
x = np.linspace(-6, 6, 200)
axes[1].semilogy(x, 0.5 * np.exp(-np.abs(x)), "k-", lw=0.6, label="exp(-|x|)/2")
axes[0].set_xlabel("dx at dt*")
axes[1].set_xlabel("dx / sqrt(2 Dbar dt*)")
for ax, low in zip(axes, lowest):
    # The fits' far tails would otherwise stretch the axis decades below the data.
    if low < float("inf"):
        ax.set_ylim(bottom=low / 3)
    ax.set_ylabel("P")
    ax.legend(fontsize=7)
save(fig, a.out)
