"""The humans SPEC ``study``: the human model that best predicts, by leaving one agent out, what the
study's people did with an agent whose games it never saw.  The toolkit's default humans.

``study`` is read from ``narrow_road/humans/study.json`` (JSON only: coefficients and weights, nothing
that runs code).  Its ``meta.manifest`` records how it was fitted (the recipe, its settings, the export
and its SHA-256, the command that regenerates it: ``python scripts/fit_study_humans.py``) and its
validation numbers (leave-one-agent-out on the four agents as played, and in-sample).
Its recipe (:data:`STUDY_RECIPE`, fitted by :func:`narrow_road.humans.study_recipes.fit_study`: a
dataset -> a humans Policy, so a validation harness refits it per fold) lives in
:mod:`narrow_road.humans.study_recipes` with the fitting code: loading the shipped model imports none of it.  ``study`` is the conditional logit with a continuous per-game trait
(:mod:`narrow_road.humans.random_effects`), integrated on 13 Gauss-Hermite nodes: the sections below say why
and what it scores (the last one: why 13 nodes rather than 9).

What the validation showed (leave-one-agent-out on the shared export, each fold fitted on the other
three agents' games and simulated against the held-out agent as played: randomBehavior = a fresh uniform
legal move, the others = their tables; chi-square = sum over agents of ((pred - real)/SE_real)^2,
target < 9.49; collision chi-square binomial at the predicted rate).  Numbers from
``scripts/loao_humans.py`` (10-20k simulated games per agent):

====================================  ==========  ===============  =========  ==========
model                                 chi2 score  chi2 collisions  score MAE  coll. MAE
====================================  ==========  ===============  =========  ==========
Laplace tables (velocity)             58.2        40.1             14.3       11.9 pp
behaviour cloning (logistic)          6.8         14.5             6.8        8.1 pp
conditional logit, 1 type             51.6        9.9              13.4       5.3 pp
  + per-game history features         47.4        8.3              13.2       5.4 pp
  2 types (per-game mixture)          37.7        12.9             12.6       6.3 pp
  3 types                             34.5        12.2             11.4       6.0 pp
1 type + outcome term (weight 1)      60.5        11.4             14.6       5.6 pp
1 type + collision-only term (0.3)    51.6        9.8              13.4       5.3 pp
KL soft response (lam 3 or 10)        -           -                -          -
ensemble 0.5 BC + 0.5 logit-3-types   9.5-10.3    12.5-12.7        8.2-8.5    7.2-7.4 pp
ensemble 0.7 BC + 0.3 logit-3-types   7.8         14.0             8.1        8.0 pp
====================================  ==========  ===============  =========  ==========

Until this revision ``study`` was the 0.5 / 0.5 ensemble (``narrow-road validate-humans``, 10k games per
agent: chi-square 12.1 / 7.4, MAE 9.9 points / 5.9 pp, score inside its predictive interval for 2 of 4
agents).  Every conditional model missed the held-out *semi-careful* agent: against it the real people
break the mutual-yield dance quickly (they come up from a bay after ~3 waits where the agent stands
waiting; 36% per step), while the other three agents' games never show an agent that waits for the human
in a bay, so every model fitted on them waits there and a third to a half of the simulated games time
out; and with the agent pulled over beside them they do not pass.  Outcome matching on the training
agents and per-game history features did not help that fold.

**The no-timeout prior** (:class:`~narrow_road.humans.conditional.FitConfig` ``no_timeout``) is what
did: none of the study's 328 games timed out - against any of its agents - so the fit adds the
log-likelihood of that fact had the G training games been played against *probe agents that wait*,
``G log(1 - P_timeout(probe))`` per probe, computed exactly by the outcome chain.  The probes are the
toolkit's rule agents that yield or wait and are not agents of the study (``careful``, ``theorem-B``,
``theorem-B-yield``), so a fold never sees its held-out agent; weight 1 is that likelihood as is (not
tuned).  Leave one agent out with the harness (2000 games per agent, seed 0, ``folds 0``):

================================================  ==========  ===============  =========  ==========  =========
model                                             chi2 score  chi2 collisions  score MAE  coll. MAE   coverage
================================================  ==========  ===============  =========  ==========  =========
behaviour cloning (logistic)                      13.5        13.9             10.6       8.5 pp      2/4, 3/4
ensemble 0.5 BC + 0.5 logit-3 (previous study)    14.2        10.2             10.6       6.3 pp      2/4, 3/4
nested ensemble BC + logit-3 (inner-LOAO weight)  34.0        13.1             15.2       7.6 pp      2/4, 3/4
logit-1 + no-timeout prior 0.3                    18.1        14.0             12.3       7.0 pp      2/4, 3/4
logit-1 + no-timeout prior 1                      23.9        18.7             13.8       9.1 pp      1/4, 3/4
ensemble 0.5 BC + 0.5 logit-1-nt                  16.3        14.3             12.0       7.5 pp      3/4, 3/4
ensemble 0.3 BC + 0.7 logit-1-nt                  20.3        16.9             13.3       8.5 pp      1/4, 3/4
**logit-3 + no-timeout prior 1 (study)**          **6.9**     **8.4**          **6.0**    **4.9 pp**  3/4, 3/4
ensemble 0.5 BC + 0.5 logit-3-nt                  8.1         11.2             8.1        6.6 pp      3/4, 3/4
ensemble 0.3 BC + 0.7 logit-3-nt                  7.4         8.6              6.9        5.7 pp      3/4, 3/4
================================================  ==========  ===============  =========  ==========  =========

(coverage: agents whose real mean score / collision rate lies in its 95% predictive interval.)  The
nested ensemble shows why weights chosen on the other agents fail: three of the four inner selections
put 0.75 on BC, but the semi-careful fold - whose three training agents never wait - picks the pure
logit, which times out against it.  ``study`` was then the three-type logit with the no-timeout prior
(an ensemble of one member, for the ensemble's batch-1 path in GridRoad-v0; now the trait model below,
the same wrapper).  Its manifest
(``scripts/fit_study_humans.py``, the fits shared by both validations): with the harness, 10k games per
agent, leave one agent out chi-square 5.6 (score) / 7.3 (collisions), MAE 5.4 points (noise floor 5.1)
/ 4.4 pp, 3 of 4 agents inside both predictive intervals; in sample 1.7 / 1.3, 4 of 4.  With the older
script harness (20k games; its random agent a fresh uniform draw, not the agent as played) 4.2 / 10.7.
Both chi-square targets are met; the coverage target is not: the semi-aggressive agent's real score
(-58.3) lies outside its interval (predicted -72.6, collisions 76% vs 66%) - every model tried
over-predicts collisions against it.  Caveats: the number of types (3) and the
choice among these ~10 variants were made on these same four folds, so the numbers are slightly
optimistic; the probe agents are a modelling assumption (people do not wait forever whatever the agent).

**The semi-aggressive miss (investigated, not fixed).**  Against the semi-aggressive agent the real people
pull over far more than the other agents' games teach: one cell from the agent with a bay beside them
they go down in 84% of their moves (the fold's model: 70%; against the other three agents people do so
in 67%), and waiting in a bay with the agent one cell away they stay 48% (model 36-42%).  People
collide with semi-aggressive twice as often as with aggressive (66% vs 32%), so meeting this agent is
unlike meeting any of the other three, and the other agents' games cannot show how much more people
yield to it.  The fold's prediction is moreover not pinned down by its games: the three-type mixture
likelihood has many local maxima (20 independently jittered starts of the moves-only fit reach 7 of
them, spread over 12 log-likelihood), and maxima within 3.2 log-likelihood of each other after the
prior predict -60.7 to -73.2 for this agent (the shipped recipe's start reaches -73.2 / 76.9% in exact
expectation; a better maximum, reached by 3 of those 20 starts, -64.6 / 70.1%, which the restarts
below did not reach).  Eight variants tried (the rows under the first), each fitted on the three other
agents' games only and scored by
the exact expected outcome against semi-aggressive as played (real, replayed through the rules: -58.2
/ 65.9%; the 95% predictive interval is about +-12 points / +-9.5 pp around a prediction), none
adopted:

=========================================================  ==================  ============
variant (fold without semi-aggressive)                      score / collisions  verdict
=========================================================  ==================  ============
shipped recipe (one start, jitter 0.01)                     -73.2 / 76.9%       miss
best likelihood of 12 starts (jitter 0.01)                  -73.2 / 76.9%       did not work
best likelihood of 16 starts (jitter 0.3)                   -73.2 / 76.9%       did not work
likelihood-weighted average of the 3 best maxima (9 types)  -70.6 / 74.8%       did not work
no no-timeout prior (weight 0) / weight 0.3                 -72.5 / 76.4%       did not work
best likelihood of 40 starts (jitter 0.01)                  -64.6 or -73.2      did not work
40 starts of 40 iterations, the best 3 finished             -64.6 or -73.2      did not work
100 starts of 30 iterations, the best 5 finished            -64.6 or -73.2      did not work
=========================================================  ==================  ============

The restarts (``FitConfig.restarts``, ``screen``, ``keep``) reach the better maximum (-64.6 / 70.1%) for
some generators and not for others: 40 screened starts for 1 of 3 seeds, 100 for 2 of 3; in
``validate-humans`` (4,000 games, seed 0, ``--folds 0``) 40 full starts happened to reach it (leave one
agent out chi-square 1.73 / 2.74, all four agents inside both intervals) while
``scripts/fit_study_humans.py`` (a fresh generator per fit) with 40 screened starts did not (10,000
games: 5.18 / 6.84, semi-aggressive -73.3, 3 of 4).  Picking the generator that lands well would be
tuning on the held-out agent, so none is adopted: the maximum that fixes the fold is rare (3 of 20
independently seeded starts reached it, none of 24 drawn in a row from one generator).  The same
fragility shows in the harness with the shipped one-start recipe: ``validate-humans`` draws each fold's
start from one generator shared across its folds, so at 4,000 games and seed 0 it lands the
semi-aggressive fold at -65.4 (chi-square 1.99 / 3.09, all four inside both intervals) against -73.3
in the manifest.  Not a pass.

(the prior is not the cause: without it the fold predicts the same).

**People who adapt within a game (``adaptive``, :mod:`narrow_road.humans.adaptive`): tried, not adopted.**
The three-type recipe (``study`` until the trait model below: three types, ridge 1, no-timeout prior 1, one
start) with a capped summary of the agent's game so far added to the features: its moves toward the human
while both were on the road (cap 2) and whether it had waited before its last move, alone and with the human
in its way / in a bay. The outcome chain, the prior's exact adjoint and the simulation run on the augmented
state (velocity state x 6 summary values), so nothing else changed; the summary (the brief's suggestion) was
fixed before any fold was scored, after one look at how often people pulled over at a gap of one, by agent
and summary. ``validate-humans --humans adaptive --humans study --episodes 10000 --folds 0 --seed S``,
``study`` then the three-type logit (each seed its own fit generators; the three types in the same runs;
load 8-12):

====  ===========================  =====================  ============  =================================
seed  adaptive chi2 score / coll.  MAE points / pp        coverage s/c  semi-aggr. / random / semi-careful
====  ===========================  =====================  ============  =================================
0     12.8 / 20.9                  9.7 / 7.2              1/4, 2/4      -74.0 / -45.6 / +6.6
1     6.7 / 10.7                   6.2 / 4.5              2/4, 3/4      -60.3 / -44.6 / +5.3
2     8.2 / 16.9                   7.0 / 5.1              2/4, 3/4      -60.5 / -44.3 / +7.2
3     14.9 / 22.7                  10.4 / 7.8             1/4, 2/4      -75.2 / -43.8 / +6.5
4     7.0 / 13.8                   6.3 / 4.6              2/4, 3/4      -59.4 / -45.0 / +6.2
====  ===========================  =====================  ============  =================================

(real, replayed: semi-aggressive -58.2, random -59.4, semi-careful -2.3.)  The three types in the same runs:
chi-square 1.4-8.2 / 2.6-10.8, semi-aggressive -64.3, -64.1, -72.0, -75.8, -75.7 (4 of 4 inside for seeds 0
and 1 only: the maxima lottery above).  In sample ``adaptive`` is as good (1.5-2.6 / 1.2-2.3, 4 of 4; three
types 1.7-1.9 / 1.0-1.7).  So the summary moves the semi-aggressive fold into its interval for 3 of 5 seeds
(from 2 of 5), but the random agent's fold is predicted 14-16 points too kind (collisions 49-50% against
59%) and the semi-careful agent's 8-10 points too kind (collisions 5-6.5% against 14%) in every seed: the
collision chi-square fails (10.7-22.7) every time.  Why: each summary value is seen mostly against one
agent, so its coefficients act as an agent label.  Against the aggressive, semi-aggressive and semi-careful
agents "no push yet" is exactly the first move of each game (72, 88, 86 moves), while the random agent
rarely comes on and its games sit there all game (775 of its 945 human moves); every move with "the agent
has waited, no push" is against the random agent, and 77% of those with "waited after two pushes" against
semi-careful.  Pushes alone (looked at after the fact, so not adoptable; two seeds, a fresh generator per
fit, exact outcomes) break the same two folds the same way (random -43.8, semi-careful +5.9) and land
semi-aggressive at -56.0 or -76.4.  The inner choice (recipe ``adaptive-inner``: none / pushes / pushes +
waits chosen per fit by leaving out each of its own training agents, exact chi-squares) agrees: the
semi-aggressive fold's own agents pick no summary (inner chi-square 6.5 against 27.2 pushes only, 18.6
both), and so do the other three folds' (seed 0) - from three agents the effect is not identifiable.
With the harness (10,000 games, ``--folds 0``, seeds 0-4) ``adaptive-inner`` picks no summary in 23 of its
25 fits (every fold and the in-sample fit; pushes + waits for the random fold at seeds 3 and 4, whose
inner maxima differ), so it is mostly the three-type logit refitted from another start draw: chi-square
1.47 / 2.73, 2.12 / 3.61, 1.77 / 2.78 (4 of 4; semi-aggressive -64.3, -65.5, -64.7), then 12.0 / 12.9
(semi-aggressive -75.3 and random -43.9 outside) and 5.7 / 5.6 (random -44.5 outside); in sample
1.5-2.4 / 1.0-2.3.  Not a pass (3 of 5 seeds): the three types' maxima lottery, which three draws won,
plus the summary's damage where it was chosen; and its 53 fits per validation take 265-894 s of wall
time at load 3-8 (``study``'s budget is 120 s).  The held-out move log-likelihood (5-fold by game) is a
little better with the summary, -0.5895 per move against the three types' -0.5907, while its outcomes are
worse: per-move fit is again not the test.  Beside the trait model (below; the same harness, seeds and simulated games: 4 of
4 in all five, chi-square 5.4-6.9 / 3.0-4.1) ``adaptive`` is worse in every seed.

**A continuous trait instead of three free types (``study`` since this revision: every target met for
every seed tried).**  The three-type
mixture's maxima come from its freedom: three weights and three coefficient sets, any permutation of them
alike.  :mod:`narrow_road.humans.random_effects` (recipe ``trait``) removes that freedom instead of
searching it: each game's participant draws an "assertiveness" ``z ~ N(0, 1)`` that moves every
coefficient along one fitted direction ``D`` (``theta0 + z D``), integrated by 9-node Gauss-Hermite
quadrature - so the model is a mixture of 9 types with *fixed* weights on one line, played and scored
exactly as the free mixture (the engine, the outcome chain and the no-timeout prior unchanged, weight 1).
All settings a priori (9 nodes, ridge 1 on ``theta0`` and on ``D``, the training games' most likely of 3
random starts of ``D``; the moves-only fit first, the prior added from there).  The fold without
semi-aggressive, exact expected outcome against semi-aggressive as played (real -58.2 / 65.9%;
``scripts/fold_starts_humans.py``), independently seeded fits:

=========================================================  ========================================  ==========
variant (fold without semi-aggressive)                      score / collisions (fits)                 verdict
=========================================================  ========================================  ==========
three types (the old ``study``), 20 jittered starts         -60.7 .. -73.2 (7 maxima)                 not pinned
trait, 7 nodes, one start, 8 seeds                          -65.1 (5), -66.1 (2), -83.7 (1: 43 worse) pinned?
trait, 7 nodes, push-vs-yield columns only, 6 seeds         -65.5 (4), -70.2 (2)                      2 maxima
trait, 9 nodes, one start, 20 seeds                         -65.8 (17), -67.0 (2), -81.4 (1: 42 worse) 3 maxima
**trait, 9 nodes, best of 3 starts (study), 20 seeds**      **-65.8 (9), -67.0 (11)**                  **1.2 pts**
=========================================================  ========================================  ==========

(the objectives of -65.8 and -67.0 differ by 0.2 - a spread of 1.2 points, both 8 points inside the
interval; the far maximum's by 42, so the most likely of three starts never keeps it: 3 of the 60
starts reached it.)  The other folds are less pinned: without random, 6 seeds reach -47.5 (5) and
-50.7 (1); the random fold is the trait's weakest (its interval's edge is 1-2 points from the real mean).
Leave one agent out with the harness (``narrow-road validate-humans --humans trait --episodes 10000
--folds 0 --seed S``: each seed its own fit generators and simulations):

==========================  ==========  ===============  =========  ==========  =========  =================
trait (study), seed         chi2 score  chi2 collisions  score MAE  coll. MAE   coverage   in sample (chi2)
==========================  ==========  ===============  =========  ==========  =========  =================
0                           6.49        3.59             7.23       4.29 pp     4/4, 4/4   2.69 / 2.04
1                           5.57        2.99             6.63       3.85 pp     4/4, 4/4   2.41 / 1.74
2                           5.43        4.11             6.51       4.35 pp     4/4, 4/4   2.90 / 2.19
3                           6.61        3.90             7.31       4.40 pp     4/4, 4/4   2.27 / 1.62
4                           6.89        3.77             7.31       4.27 pp     4/4, 4/4   2.75 / 2.04
manifest (rng 0 per fit)    6.55        3.87             7.32       4.35 pp     4/4, 4/4   2.09 / 1.47
0, one start (not adopted)  2.50        2.06             4.43       2.98 pp     4/4, 4/4   2.41 / 1.72
==========================  ==========  ===============  =========  ==========  =========  =================

Per agent (seed 0; predicted [95% predictive interval] vs real): aggressive -12.7 [-26.2, 0.4] vs -14.5,
random -47.2 [-60.4, -33.7] vs -59.4, semi-aggressive -65.8 [-77.7, -53.7] vs -58.2, semi-careful -9.6
[-20.4, 0.7] vs -2.3; collisions 30 / 51 / 71 / 17% vs 32 / 59 / 66 / 14%.  Compared with the three
types: the semi-aggressive miss is gone (-65.8 vs -72.6), but semi-careful (-9.6 vs -0.8) and random
(-47 vs -55) move away from the real means, so the score MAE rises (6.5-7.3 vs 5.4) while both
chi-squares stay under 9.49.  Exact LOAO chi-squares of other settings (the script harness's agents, real
replayed): 9 nodes 4.8 / 3.6, 7 nodes + ``trait_ridge`` 10 6.9 / 8.0, push-vs-yield only 6.8 / 5.0
(none adopted: the settings above were fixed before these runs; 7 nodes with the logged real scores 10.5
/ 5.2, semi-careful -15.3).  The held-out move log-likelihood (5-fold by game, ``validate-humans --humans study``, 4,000 games)
is -0.6028 per move, below the three types' -0.5907: better outcomes, worse per-move fit.  The whole
default ``validate-humans $E --humans study`` (4,000 games, 5 folds: 10 fits) took 75.6 s CPU, 248 s
wall at load 6-9 (the three types: 16 s CPU).  Caveats: the random fold still has two maxima 3 points apart, and its
prediction sits near its interval's edge - inside by 1.2-2.0 points at 10,000 games (the five seeds
above), by 0.0 at the default 4,000 games (seed 0: -46.1, interval -59.4 .. -32.6, real -59.40), and
*outside* at 1,000 games (seed 0: -42.8, interval -56.6 .. -29.2): its coverage is a pass at the
targets' 10,000 games, not a margin; the number of nodes and the trait's scope were fixed a
priori, but the choice of this model among the variants tabled here was made on these four folds.

**The random agent's fold: a lapse, and the agent's stay read as pulled over (``trait-lapse``,
``trait-pulled``, :mod:`narrow_road.humans.lapse`; the diagnosis is in that module's doc - it looked at
the random agent's games).**  Neither is ``study``.  The diagnosis: most of the random fold's miss is the
model class, not only the unseen agent - fitted on all four agents (random's games seen) the trait model
still predicts random at -50.0 / 52.5% against the real -59.4 / 58.5%; the commonest collision (the agent
coming up out of its bay into the cell the human advances into) is 35% of the real games and 24% of the
simulated, because people come back up from their bay when the agent waits pulled over in front of them
(82-89% of those moves) and the fold's model, which reads "the agent stayed" as the road-holding stay
of the training agents, mostly waits.  Both variants keep every setting of the trait model (9 nodes,
ridge 1, best of 3 starts, no-timeout prior 1); exact leave-one-agent-out (``scripts/exact_loao_humans.py``:
the fits through the outcome chain against the agents as played, no simulation noise; fit seed 0, and
for trait-pulled seed 1 too, identical to 0.01):

==================================================  ==================  ====================================
variant                                             chi2 score / coll.  aggr. / random / semi-aggr. / s.-car.
==================================================  ==================  ====================================
trait (study)                                       4.95 / 3.95         -12.7 / -47.5 / -67.0 / -4.7
trait-lapse (eps by maximum likelihood: 0)          4.95 / 3.94         the same (eps 0.000 in every fold)
trait-pulled (a stay in a bay = pulled over)        3.37 / 2.66         -13.6 / -51.5 / -67.2 / -4.3
==================================================  ==================  ====================================

(real: -14.5 / -59.4 / -58.2 / -2.3.)  The lapse is not identifiable beside this logit: its maximum
likelihood rate is 0 in every fold and in sample, and also on synthetic games generated with a lapse of
0.3 - the ridge-penalised coefficients absorb a uniform tremble - so it changes nothing.  ``trait-pulled``
recodes two features from the others (an agent that stays in a bay ahead of or beside the human counts
with ``o_down``, ``o_stay`` is left to an agent holding the road): no new coefficient, no agent label; it
was fixed after the diagnosis and before any fold was scored with it.  It moves the random fold 4 points
toward the real mean and the aggressive and semi-careful folds a little, semi-aggressive 0.2 away.
Leave one agent out with the harness (``scripts/loao_sizes_humans.py --humans trait-pulled --humans study``:
exactly ``validate-humans --episodes N --folds 0 --seed S`` for N = 10,000 and 2,000 from one set of fits
per seed; both models in the same runs; load 10-15):

====  ======  ==============================  ==============================  ================================
seed  games   trait-pulled chi2 / MAE / cov.  study (trait) chi2 / MAE / cov.  random: pulled vs study [margin]
====  ======  ==============================  ==============================  ================================
0     10,000  3.63 / 2.27, 5.3 / 3.0, 4+4/4   4.29 / 3.10, 5.8 / 3.9, 4+4/4    -51.9 [5.5] vs -47.8 [1.9]
0     2,000   4.04 / 2.68, 5.9 / 3.5, 4+4/4   5.75 / 4.48, 7.0 / 4.9, 3+4/4    -50.0 [4.3] vs -45.7 [-0.1]
1     10,000  3.75 / 2.97, 5.0 / 3.5, 4+4/4   6.17 / 3.52, 7.0 / 4.2, 4+4/4    -49.7 [4.4] vs -47.8 [2.2]
1     2,000   5.02 / 4.38, 6.1 / 4.4, 4+4/4   9.60 / 5.91, 9.0 / 5.6, 3+4/4    -49.0 [3.6] vs -46.0 [-0.1]
2     10,000  4.88 / 3.80, 6.0 / 4.1, 4+4/4   7.10 / 4.37, 7.5 / 4.5, 4+4/4    -48.0 [2.5] vs -46.8 [0.9]
2     2,000   5.01 / 4.92, 5.6 / 4.5, 4+4/4   6.29 / 4.20, 6.8 / 4.0, 4+4/4    -48.3 [2.4] vs -47.8 [1.8]
3     10,000  3.87 / 2.39, 5.5 / 3.1, 4+4/4   5.03 / 3.66, 6.3 / 4.2, 4+4/4    -51.7 [6.2] vs -47.4 [2.0]
3     2,000   4.14 / 2.42, 5.5 / 3.2, 4+4/4   5.27 / 3.88, 6.3 / 4.1, 4+4/4    -51.0 [5.1] vs -47.3 [2.1]
4     10,000  3.94 / 3.16, 5.2 / 3.5, 4+4/4   6.71 / 3.72, 7.5 / 4.4, 4+4/4    -51.1 [5.2] vs -47.6 [2.3]
4     2,000   2.86 / 2.34, 4.5 / 3.2, 4+4/4   4.47 / 2.08, 6.1 / 3.4, 4+4/4    -51.1 [5.6] vs -49.2 [4.0]
====  ======  ==============================  ==============================  ================================

(chi-square score / collisions, MAE points / pp, coverage score + collisions; margin = how far inside its
95% predictive interval the real -59.4 lies.)  In sample (10,000 games, seeds 0-4) ``trait-pulled``
1.57-2.47 / 1.01-1.78, 4 of 4 (``study`` 2.13-2.85 / 1.48-2.12).  Per agent (seed 0,
10,000 games): aggressive -13.4 vs -14.5, random -51.9 [-64.9, -37.6] vs -59.4, semi-aggressive -67.1
[-78.8, -55.2] vs -58.2, semi-careful -6.1 vs -2.3; collisions 31 / 55 / 72 / 15% vs 32 / 59 / 66 / 14%.
The held-out move log-likelihood (5-fold by game, the harness's fold assignment) is within the fits'
start noise of the trait's, either way: -0.6023 against -0.6028 per move with one generator per model
(5 fits each: 52 / 48 s CPU), -0.5964 against -0.5934 in ``validate-humans --humans trait-pulled --humans
study`` at its defaults (4,000 games, seed 0; the trait's own value moves by 0.01 between generators:
-0.6028 last session).  That default run: leave one agent out 4.24 / 2.44, 4 of 4 (``study`` 4.96 / 3.30,
3 of 4: random outside), in sample 2.21 / 1.47; 110.4 s wall against ``study``'s 105.8 s in the same run
(load 3-4; 222 s wall, 154 s CPU for both).  So every outcome target is met for all five seeds at both
sizes: the random fold inside by 2.4-6.2 points (the trait's -0.1-4.0: outside at 2,000 for seeds 0 and
1), every score chi-square lower than the trait's in the same run (collisions lower in 8 of 10); the
held-out move likelihood is not clearly better or worse (the shipping rule's "not worse" fails in the
default run by 0.003 per move).  The semi-aggressive
fold is now the tightest (-65.8 to -68.7, inside by 1.4-5.0 points; the trait 1.3-6.5).  *Not shipped this
session* (the runs finished at 05:38 on a machine at load 10-15, and shipping needs more than the hour
left): ``study`` would become an ensemble of one :class:`~narrow_road.humans.lapse.LapseHumans` (member recipe
``trait-lapse`` with settings ``features: pulled-over, lapse: 0`` plus the trait's: ``fit_member`` and
:func:`~narrow_road.humans.ensemble.model_from_json` already take it), and the shipped move tables
(:mod:`narrow_road.humans.type_tables`) would have to be built on its features (today such a model builds
its own at first use, ~0.1-0.3 s, and the shipped-table tests assume the base features); then
``fit_study_humans.py``, ``ship_study_tables.py``, the README and the report's numbers.
Caveats: the recoding was chosen after looking at the random agent's games (principled - it is how any
agent's stay reads, and it has no free setting - but the random fold is no longer strictly unseen by the
modeller), and the fold still predicts random 7-11 points too kind: the remaining miss is the model class
(in sample -48.8 to -52.3 against -59.4).

**More heterogeneity: two traits, 13 nodes, a heavier-tailed trait (:mod:`narrow_road.humans.two_traits`;
tried, not adopted).**  The trait moves every coefficient along one line, so people differ only in "more or
less assertive".  Recipe ``trait-2d`` adds a second independent trait (``theta0 + z1 D1 + z2 D2``, ``z ~
N(0, I)``, a 4 x 4 Gauss-Hermite grid = 16 types, the size fixed a priori for the 120 s budget; only the
plane ``D1 D1' + D2 D2'`` is identified, the grid's weights and the ridge being rotation-free), fitted as
``trait`` (the one-type fit with random D's, best of 3 moves-only starts, then the no-timeout prior at
weight 1).  Then the brief's next variants, their settings fixed before any fold was scored: ``trait-n13``
(the trait on 13 nodes: is 9 enough?) and ``trait-laplace`` (one trait of unit variance with Laplace tails,
written as the normal scale mixture ``z = sqrt(V) x``, ``V ~ Exp(1)``: 5 Hermite x 3 Laguerre nodes = 13
types).  Each fold fitted from independently seeded generators (``scripts/fold_starts_humans.py``, exact
expected outcome against the held-out agent as played; the training objective is the penalised negative
log-likelihood, lower is better):

==============  ====================================================  ==================================
recipe          without semi-aggressive (real -58.2 / 65.9%)          without random (real -59.4 / 58.5%)
==============  ====================================================  ==================================
trait (study)   -65.8 (9), -67.0 (11) of 20 (above)                  -47.5 (5), -50.7 (1) of 6; 1166.8
trait-2d        -56.0 .. -73.6 over 8 fits (-70.7, -72.3, -56.0,      -45.5 (2), -40.9, -44.3 of 4;
                -73.6, -70.5, -71.0, -69.6, -66.2): 8 maxima,         3 maxima, 1126.0 .. 1132.3
                objectives 1270.6 .. 1284.9
trait-n13       -66.0 (3 of 3), 1313.41                               -49.2 (3 of 3), 1166.94
trait-laplace   -67.0 (3 of 3), 1311.99                               -50.7 (3 of 3), 1165.41
==============  ====================================================  ==================================

So the second trait buys ~40 log-likelihood on a fold's training games and is not identifiable: its
maxima are spread over 14 objective points and 17.6 score points for the semi-aggressive fold - the three
free types' lottery again - and it moves the random fold the wrong way.  Its held-out move log-likelihood
(5-fold by game, ``validate-humans --humans trait-2d --humans study --folds 5 --seed 0``) is -0.6197 per
move against -0.5934 for ``study`` in the same run: the extra 128 coefficients overfit.  Leave one agent
out (``validate-humans ... --episodes 10000 --folds 0 --seed 0``, the same run): chi-square 9.33 / 8.50,
MAE 8.4 / 5.5 pp, 3 of 4 for both (semi-aggressive -74.1 [-84.3, -62.3] vs -58.2, collisions 77% vs 66%;
random -48.7), in sample 1.68 / 1.25; ``study`` 4.29 / 3.10, 4 of 4.  Rejected at the first seed.

Both one-trait variants are pinned (every seed the same maximum in both folds), and the Laplace trait is
the more likely on the training games (by 1.4-1.5 in both folds against the normal trait on as many nodes,
with as many coefficients); it lands the random fold at -50.7, the trait's rarer maximum there (1 of 6), 3
points nearer the real mean than its usual -47.5.  The harness (``scripts/loao_sizes_humans.py --humans
trait-laplace --humans study --seeds S --episodes 10000 2000``: the numbers of ``validate-humans ...
--episodes N --folds 0 --seed S`` for both sizes from one set of fits; ``!`` = outside the 95% interval):

===============  ===============================  =============  =====================================  ===================
recipe, seed     10k: chi2 s/c, MAE, cover        10k random/SA  2k: chi2 s/c, cover                    in sample 10k
===============  ===============================  =============  =====================================  ===================
trait-laplace 0  4.70 / 3.26, 6.5 / 4.1, 4/4 4/4  -50.5/-67.5    5.49 / 4.15, 4/4 4/4 (random -47.7)    2.45 / 1.76, 4/4 4/4
trait-laplace 1  4.73 / 3.20, 6.5 / 4.0, 4/4 4/4  -50.1/-67.3    5.24 / 4.10, 4/4 4/4 (random -50.8)    2.46 / 1.69, 4/4 4/4
trait-laplace 2  3.96 / 4.11, 5.6 / 4.6, 4/4 4/4  -50.4/-67.4    3.85 / 4.95, 4/4 4/4 (random -52.4)    2.87 / 2.04, 4/4 4/4
trait-laplace 3  4.30 / 3.06, 6.3 / 4.0, 4/4 4/4  -51.2/-67.2    5.97 / 4.27, 4/4 4/4 (random -50.4)    2.50 / 1.76, 4/4 4/4
trait-laplace 4  5.30 / 3.59, 6.9 / 4.4, 4/4 4/4  -50.0/-67.4    3.83 / 1.99, 4/4 4/4 (random -50.4)    3.37 / 2.58, 4/4 4/4
trait-n13 0      4.87 / 2.72, 6.5 / 3.5, 4/4 4/4  -48.5/-65.5    5.32 / 3.10, 4/4 4/4 (random -48.4)    2.26 / 1.55, 4/4 4/4
trait-n13 1      4.27 / 2.09, 6.0 / 3.1, 4/4 4/4  -49.9/-65.3    6.62 / 3.94, 4/4 4/4 (random -48.9)    2.19 / 1.46, 4/4 4/4
trait-n13 2      5.59 / 3.17, 6.9 / 3.7, 4/4 4/4  -48.1/-66.5    5.26 / 3.47, 4/4 4/4 (random -47.8)    2.56 / 1.77, 4/4 4/4
trait-n13 3      6.26 / 3.38, 7.2 / 4.1, 4/4 4/4  -49.0/-67.2    6.74 / 3.39, 4/4 4/4 (random -48.8)    2.36 / 1.64, 4/4 4/4
trait-n13 4      5.37 / 3.20, 6.7 / 3.6, 4/4 4/4  -49.0/-67.1    3.58 / 1.75, 4/4 4/4 (random -49.8)    2.29 / 1.62, 4/4 4/4
study 0          4.29 / 3.10, 5.8 / 3.9, 4/4 4/4  -47.8/-65.4    5.75 / 4.48, 3/4 4/4 (random -45.7!)   2.13 / 1.48, 4/4 4/4
study 1          6.17 / 3.52, 7.0 / 4.2, 4/4 4/4  -47.8/-66.2    9.60 / 5.91, 3/4 4/4 (random -46.0!)   2.31 / 1.68, 4/4 4/4
study 2          7.10 / 4.37, 7.5 / 4.5, 4/4 4/4  -46.8/-67.3    6.29 / 4.20, 4/4 4/4 (random -47.8)    2.85 / 2.12, 4/4 4/4
study 3          5.03 / 3.66, 6.3 / 4.2, 4/4 4/4  -47.4/-66.7    5.27 / 3.88, 4/4 4/4 (random -47.3)    2.16 / 1.50, 4/4 4/4
study 4          6.71 / 3.72, 7.5 / 4.4, 4/4 4/4  -47.6/-66.4    4.47 / 2.08, 4/4 4/4 (random -49.2)    2.70 / 1.99, 4/4 4/4
===============  ===============================  =============  =====================================  ===================

(SA = semi-aggressive; ``trait-n13`` from its own runs, ``--humans trait-n13 --seeds 0 1 2 3 4``, the same seeds; ``study`` = the
trait, second in the runs of ``trait-laplace``; real: random -59.4, semi-aggressive -58.2.)  The random
fold's real mean lies inside its score interval by 3.8-4.9 points at 10,000 games and 2.1-6.7 at 2,000 for
``trait-laplace``, 2.6-4.2 and 1.4-4.0 for ``trait-n13``, 0.9-2.3 and -0.1 (outside, seeds 0 and 1) to
4.0 for ``study``; every other agent of every run inside both intervals.  Fit time of the four folds (wall,
load 3-14, so only the same run compares): ``trait-laplace`` 243-524 s, ``study`` 114-271 s in the same
runs; ``trait-n13`` 86-297 s (13 types against 9: about 1.4x the trait's per evaluation, so the default
``validate-humans --humans study`` (66 s) would be about 90 s; not measured on a quiet machine).

The held-out move log-likelihood (5-fold by game, the folds of ``validate-humans --seed 0``, one generator
per recipe): trait -0.5929, trait-n13 -0.5933, trait-laplace -0.6134 per move.  The differences come from one
fold (the other four agree within 9 log-likelihood), where the trait and trait-n13 each reach two maxima
with different held-out scores (three generators each; training objective with the prior): trait -572.0
(1 of 3) or -601.2 (2 of 3, 1168.1), trait-n13 -578.2 (2 of 3, 1162.0) or -629.9 (1 of 3, 1167.0); the
Laplace trait -631.8 (3 of 3, 1158.9).  So the trait's and trait-n13's per-move numbers move by 0.01-0.017
with the start drawn (the trait's other maximum gives -0.6023: the -0.6028 of the manifest's run), more
than the gap between them, and the Laplace trait is pinned below both.  The move likelihood does not
separate the trait from trait-n13 beyond that lottery, and by the brief's rule (not worse than the
trait's: -0.5929 here) neither variant ships; both meet every outcome target at 10,000 and 2,000 games for all five seeds, where ``study`` misses at 2,000 for two.
``trait-n13`` is the same model as ``study`` integrated more accurately (the same likelihood to 0.2 on a
fold's games), so it would be the least tuned change if the lead reads its -0.5933 against -0.5929 as a tie
within the lottery above.

What the random games show (looked at after the fact, to understand the miss; nothing above was chosen
on them): a third of them (35.4%) end with the agent coming up from the bay one column ahead as the person
advances into that column, against 24.7% in the trait fold's simulated games; real people are in that
position 0.89 times per game, the fold's simulated people 0.52.  Facing the random agent on the road one
cell away, real people pull over in 65% of their moves (against the other agents: 71%) but the fold's
people only 39% (advancing 42% against the real 17%): the random agent's erratic last moves (it came up,
went down, stayed) are feature values the three table agents rarely produced, and the model extrapolates
them to pushing.  A latent trait changes who people are, not how they read an agent they have never seen,
which is why none of these variants moves that fold by more than 3 points.

**``study`` since this revision: the trait on 13 nodes** (``STUDY_RECIPE``: the trait recipe with
``nodes: 13``; everything else as before).  The lead's reading of the runs above: ``trait-n13`` is the
trait model with its integral over ``z`` computed more accurately, not a new model - its fits reach the
same training likelihood to 0.2, and the prediction for the random fold moves by 1.5 points from 9 to 13
nodes, which says 9 nodes had not converged there.  That choice was made after the 9-node results were
seen, among the variants of this docstring (two traits, 13 nodes, a Laplace trait, ``trait-pulled``); it is
the one that changes no modelling assumption.  ``python scripts/fit_study_humans.py`` (76 s, load ~2):
its own harness (20,000 games, the random agent a fresh uniform draw) 2.37 / 3.01, 4 of 4; its stored
``validate-humans`` run (10,000 games, seed 0) leave one agent out 4.91 / 2.73, 4 of 4 for both, in sample
2.40 / 1.78.  The lead's ``scripts/loao_sizes_humans.py --humans study --seeds 0 1 2 3 4 --episodes 10000
2000`` gives exactly the ``trait-n13`` rows above (every target met at both sizes for every seed; the
random fold inside its score interval by 2.6-4.2 points at 10,000 games and 1.4-4.0 at 2,000; the
tightest agent of all 10 runs semi-careful at seed 3, 2,000 games, inside by 1.2).  The default
``narrow-road validate-humans --humans study`` (4,000 games, seed 0, 5-fold move likelihood, load 0.9):
84 s wall (budget 120 s; the 9-node trait 77 s in the next run), leave one agent out 5.62 / 3.15, 4 of 4
for both, in sample 2.45 / 1.70; held-out move log-likelihood -0.6101 per move against -0.6028 for the
9-node trait in the same harness (the trait2 helper's runs: -0.5933 against -0.5929; a fold's start
lottery moves either by 0.01-0.017) - so per-move fit did not improve and may be slightly worse, while
every outcome target now holds with a margin at the demo's 2,000 games.  The random fold is still
predicted 10-11 points too kind (-48 to -50 against -59.4): the model class's miss described above.
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.humans.ensemble import EnsembleError, model_from_json
from narrow_road.policy import Policy, shared_copies
from narrow_road.registry import make_humans, register_humans

STUDY_PATH = Path(__file__).resolve().parent / "study.json"

# the recipe of the shipped model (scripts/fit_study_humans.py writes these into the manifest; fitted by
# narrow_road.humans.study_recipes.fit_recipe) (an ensemble of one member: the ensemble's batch-1 path serves
# GridRoad-v0)
STUDY_RECIPE = {"kind": "ensemble", "members": [
    {"weight": 1.0, "recipe": "trait", "settings": {"nodes": 13, "scope": "all", "ridge": 1.0, "trait_ridge": 1.0,
                                                    "no_timeout": 1.0, "restarts": 3}}]}


class StudyModelError(ValueError):
    """The shipped ``study`` model is missing or damaged, or a recipe of its form is not known; the message
    names the file or the recipe."""


@lru_cache(maxsize=4)
def _study_json() -> str:
    try:
        return STUDY_PATH.read_text()
    except FileNotFoundError:
        raise StudyModelError(f"the shipped model {STUDY_PATH} is missing (regenerate it with "
                              "`python scripts/fit_study_humans.py`)") from None


_LOADED: dict = {}


def load_study(cfg: GridConfig | None = None) -> Policy:
    """A fresh instance of the shipped ``study`` humans (each call its own per-game state).  The instances
    of one process are copies of one model read once (:func:`narrow_road.policy.shared_copies`): they share
    its per-board tables (built on first use, ~0.1 s), so three agents evaluated against ``study`` build
    them once."""
    if cfg not in _LOADED:
        _LOADED[cfg] = _read_study(cfg)
    return shared_copies(_LOADED[cfg], 1)[0]


def _read_study(cfg: GridConfig | None) -> Policy:
    try:
        d = json.loads(_study_json())
    except json.JSONDecodeError as e:
        raise StudyModelError(f"{STUDY_PATH}: not valid JSON ({e})") from None
    try:
        m = model_from_json(d, str(STUDY_PATH), cfg)
    except (EnsembleError, ValueError) as e:
        raise StudyModelError(str(e)) from None
    m.name = "study"
    m.spec = "study"
    return m


def manifest() -> dict:
    """The shipped model's manifest (how it was fitted, its validation numbers)."""
    return dict((json.loads(_study_json()).get("meta") or {}).get("manifest") or {})


def default_humans(cfg: GridConfig | None = None) -> tuple[Policy, str]:
    """(Policy, name) of the default humans for a board: ``study`` (fitted on the study's 2 x 6 board; its
    conditional members play any board through their relative features), else - when it cannot play
    the board at all - the ``mixed`` population."""
    cfg = cfg or GridConfig()
    m = load_study(cfg)
    try:
        m.reset(cfg, HUMAN, 1, np.random.default_rng(0))
        return m, "study"
    except ValueError:
        return make_humans("mixed", cfg), "mixed"


@register_humans("study", "the default: fitted on the study's games, validated by leaving one agent out "
                          "(narrow_road/humans/study.json)")
def _study_humans(cfg=None, **kw):
    if kw:
        raise TypeError(f"study takes no options, got {sorted(kw)}")
    return load_study(cfg)


__all__ = ["default_humans", "STUDY_PATH", "STUDY_RECIPE", "load_study", "manifest", "StudyModelError"]
