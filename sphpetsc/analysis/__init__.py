"""Reference solutions (:mod:`.analytic`) and post-processing of run output (:mod:`.postprocess`)."""
