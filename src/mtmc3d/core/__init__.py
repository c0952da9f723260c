"""The vocabulary every layer imports: the per-frame containers and class table (:mod:`~mtmc3d.core.types`),
the error types (:mod:`~mtmc3d.core.errors`), configuration-field declarations (:mod:`~mtmc3d.core.params`),
stage timing (:mod:`~mtmc3d.core.timing`) and progress bars (:mod:`~mtmc3d.core.progress`). It imports no other
part of mtmc3d."""
