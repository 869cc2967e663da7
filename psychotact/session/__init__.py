"""The study session: schedule, runner, stimulus, recorder, journal, resume and replay."""
