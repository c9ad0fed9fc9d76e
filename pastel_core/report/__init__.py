"""Run reports for people: ``report.html`` of a scene's run folder and of a dataset job.

Built from what a run wrote (``report.json``, ``stages/*.json``, the figures and the store's
arrays), never by recomputing a stage; plain HTML and CSS from ``templates/``; every image is a
file beside the page, linked relatively, so the folder can be copied or served as it is.
"""
