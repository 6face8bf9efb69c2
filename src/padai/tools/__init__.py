"""The tools around the core: the `padai` command line (`cli`), reports and figures (`report`,
`render`), Rerun logging (`rerun_log`) and the benchmarks (`bench`)."""
