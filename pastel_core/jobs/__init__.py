"""Jobs above one scene, as plain functions: dataset discovery and summaries,
nightly benchmark comparisons, ablation variants and tables. The flows in
``flows/`` run them; nothing here imports Prefect."""
