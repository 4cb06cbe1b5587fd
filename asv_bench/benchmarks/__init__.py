"""asv benchmark suites of sklmotion (one ``bench_<module>.py`` per stage)."""
