"""Every model of people in one place: the paper's Laplace-rule model of the human's moves
(:mod:`.laplace`), scripted player types (:mod:`.players`) and populations of them (:mod:`.populations`),
their maximum-likelihood calibration on the study's games (:mod:`.calibrate`), behaviour-cloned players
(:mod:`.bc`) and the held-out log-likelihood comparison of all of them (:mod:`.likelihood`); the
feature-based conditional models (:mod:`.features`, :mod:`.conditional`, fitted with the exact outcome
chain of :mod:`.outcomes`), ensembles of models (:mod:`.ensemble`), people who adapt to the agent
within a game (:mod:`.adaptive`), one or two latent traits per game (:mod:`.random_effects`, :mod:`.two_traits`) and the shipped default ``study`` (:mod:`.study_model`, whose docstring records what the leave-one-agent-out validation showed; its recipe and fitting code: :mod:`.study_recipes`).

Importing this package imports none of them: the modules that register humans SPECs are SPEC providers
(:data:`narrow_road.SPEC_INDEX`: the named populations and ``pop:`` in :mod:`.populations`, ``study`` in
:mod:`.study_model`, ``model:PATH`` and ``bc:PATH`` in :mod:`.model_files`), loaded when a SPEC needs them, and
the modules that register recipes are named in :data:`narrow_road.RECIPE_INDEX`, loaded when a recipe is
looked up (:func:`narrow_road.humans.recipe.resolve`, :func:`~narrow_road.humans.recipe.recipe_names`).
A new module that registers either is named there, not imported here.
"""
