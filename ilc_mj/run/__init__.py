"""Running a controller on a task: the trial loop (``runner``), the one result type
(``results.Run``, arrays shaped (trial, time, channel)) and its metrics (``metrics``)."""
