"""The benchmark job: every (task, controller) pair of the catalogue, headless, in parallel.

``plan`` lists the jobs from the task files, ``execute`` runs them in a process pool into a
results directory whose files ``layout`` names and reads; ``report``, ``figures`` and
``rrlog`` turn a results directory into report.md, PNG figures and a rerun recording.
"""
