"""Storage of results on disk: the one writer and reader of every file a run, a study or a search leaves."""
