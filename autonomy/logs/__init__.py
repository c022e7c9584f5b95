"""murk's MCAP logs, one module a job: `write` (the Recorder a run writes with), `read` (open_log -> RunLog, one
reader that picks its strategy from the file), `summary` (what `murk logs summary` prints), `plots`, `export`
(CSV / Parquet / JSON lines, and `recover` for a killed run's log), `replay` (a run's transitions fed to a learner
offline), `decode` (JsonDecoderFactory, for the plain `mcap` reader's `iter_decoded_messages`). docs/logs.md lists
the channels and their schemas. Import the module you need: reading pulls in pandas and pyarrow, which writing
does not."""
