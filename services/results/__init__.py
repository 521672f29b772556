"""What a run leaves behind, read back: timeseries.csv (`timeseries`), the metrics of summary.json
(`metrics`), the summary itself (`summary`) and the plots (`plots`)."""
