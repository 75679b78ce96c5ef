"""The optimal-control core: one race as phases joined by links, one builder, one driver, one check.

- :mod:`planner.ocp.phases`: the clock, the events, the phases and the parked charge
- :mod:`planner.ocp.program`: scaled variables and rows, IPOPT's options
- :mod:`planner.ocp.transcriptions`: the trapezoidal rule and Hermite-Simpson, one interface
- :mod:`planner.ocp.guesses`: cruises, the dynamic-programming guess, phase profiles
- :mod:`planner.ocp.nlp`: every phase and link as one NLP
- :mod:`planner.ocp.check`: the re-simulation of every phase, the limits, the refinement policy
- :mod:`planner.ocp.solution`: plans from the NLP's values, the race's plan and summaries
- :mod:`planner.ocp.drive`: the driver (orderings, starts, refinement, fallbacks)

Nothing here imports :mod:`planner.api` or :mod:`planner.cli`.
"""
