"""The paper's ablation tables on the fixed synthetic validation set (``plot-train ablate``).

config.py   the validation set and table settings (configs/ablation.yaml), validated
bench_set.py  writing / reusing the synthetic worlds, ground truth as LabelSets
runner.py   perception once per (preset, window length), several PLOT variants on it, metrics
paper.py    the paper's numbers of each table (PLOT.tex, tab/*.tex)
tables.py   one function per table: rows -> markdown in the paper's layout + JSON
"""
