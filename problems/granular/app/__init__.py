"""The application: the run configuration (:mod:`.config`), scenes, the
checks of the inputs, the backend and its default tolerances
(:mod:`.solver_tuning`), the run path (:mod:`.runner`), the writers and
output folders, the plots, and the accuracy options with the stored
converged solution and the error model (:mod:`.converged_table`,
:mod:`.error_model`).  Imports the model, never the studies or the command
line (:mod:`problems.granular.cli`, which calls both)."""
