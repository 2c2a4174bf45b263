"""The application: the run configuration (:mod:`.config`), scenes, the
checks of the inputs, the run path (:mod:`.runner`), the writers and output
folders, the plots, and the command line (:mod:`.cli`, one module per
subcommand)."""
