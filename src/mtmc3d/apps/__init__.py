"""Applications built on the library: the demo (:mod:`~mtmc3d.apps.demo`) and the paper's ablation and the rows
beyond it (:mod:`~mtmc3d.apps.ablation`)."""
