"""The tools around the core: the `padai` command line (`cli`), reports and figures (`report`,
`render`), Rerun logging (`rerun_log`), the demo and the benchmarks (`bench`)."""
