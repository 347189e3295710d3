"""Human-facing output of a campaign.

* :mod:`.table`: the plain-text results table printed by ``sma-rig campaign``;
* :mod:`.figures`: the PNG figures (identified ``K_ii`` per trial in the style
  of the paper's Figs. 1 and 2, ``T`` per element and case, the ERA
  stabilization diagram of one trial);
* :mod:`.markdown`: ``write_report(document, out_dir, era_example=None)``,
  the figures plus ``report.md``: the verdict of :mod:`.verdict` (findings
  generated from the numbers) and the sections of :mod:`.sections` (tables,
  set-up, design, identification quality), in the wording of :mod:`.wording`.
"""
