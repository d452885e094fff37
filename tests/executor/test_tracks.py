"""Following objects between perceptions (`executor.execution.tracks.match_tracks`).

A grasp that slipped leaves the object where it was, where the hand was taking it, or
somewhere on the way; the track must find it there, or the object is reported lost
although it lies in plain view (T4, seed 11: a tea bag dropped on the shelf at the end of
a relay, 33 cm from where it was picked). One that bounced off the way is found by its
look, when exactly one unclaimed object looks like it (T1, seed 17: a marker dropped on
the way to a relay came to rest on a tea bag 27 cm off it).
"""

import numpy as np

from executor.execution.tracks import Track, match_tracks
from perception.state import Belief, WorldState


def _belief(id_: str, xy: tuple[float, float], *, green: bool = True) -> Belief:
    hue = np.zeros(4)
    hue[1 if green else 0] = 1.0
    return Belief(id_, {"width": [0.065], "height": [0.075], "hue": hue, "location": list(xy)})


def _track(id_: str, xy: tuple[float, float], *, green: bool = True) -> Track:
    belief = _belief(id_, xy, green=green)
    appearance = np.concatenate([belief.values["width"], belief.values["height"], belief.values["hue"]])
    return Track(id_, appearance, np.array(xy), belief, None)


def test_an_object_is_followed_within_the_gate_and_lost_beyond_it():
    track = _track("a", (0.40, 0.35))
    match_tracks([track], WorldState([_belief("b1", (0.42, 0.36))]))
    assert track.belief is not None and track.belief.id == "b1"
    np.testing.assert_allclose(track.expected_xy, [0.42, 0.36])
    match_tracks([track], WorldState([_belief("b2", (0.28, 0.03))]))
    assert track.belief is None


def test_a_dropped_object_is_found_where_the_hand_was_taking_it_or_on_the_way():
    for p_seen in ((0.276, 0.03), (0.34, 0.19)):
        track = _track("a", (0.40, 0.35))
        track.carried_xy = (np.array([0.40, 0.35]), np.array([0.28, 0.03]))
        assert track.distance(np.array(p_seen)) < 0.01
        match_tracks([track], WorldState([_belief("b1", p_seen)]))
        assert track.belief is not None and track.belief.id == "b1", p_seen
        # Seen again: the way it was carried no longer widens where it is looked for.
        assert track.carried_xy is None
    # Of another colour, on the way, it is not taken for the dropped one.
    track = _track("a", (0.40, 0.35))
    track.carried_xy = (np.array([0.40, 0.35]), np.array([0.28, 0.03]))
    match_tracks([track], WorldState([_belief("b2", (0.28, 0.03), green=False)]))
    assert track.belief is None


def test_a_dropped_object_flung_off_the_way_is_found_by_its_look_when_only_one_is_alike():
    # Bounced 20 cm off the way: the one unclaimed object that looks like it is it.
    track = _track("a", (0.40, 0.35))
    track.carried_xy = np.array([[0.40, 0.35], [0.34, 0.20], [0.28, 0.03]])
    match_tracks([track], WorldState([_belief("b1", (0.15, 0.30)), _belief("b2", (0.28, 0.03), green=False)]))
    assert track.belief is not None and track.belief.id == "b1" and track.carried_xy is None
    # Two alike and unclaimed: which one is not known, so neither is taken.
    track = _track("a", (0.40, 0.35))
    track.carried_xy = np.array([[0.40, 0.35], [0.28, 0.03]])
    match_tracks([track], WorldState([_belief("b1", (0.15, 0.30)), _belief("b3", (0.50, -0.30))]))
    assert track.belief is None
    # One alike, but another track's object (near where that track expects it): not taken.
    still = _track("c", (0.15, 0.31))
    track = _track("a", (0.40, 0.35))
    track.carried_xy = np.array([[0.40, 0.35], [0.28, 0.03]])
    match_tracks([track, still], WorldState([_belief("b1", (0.15, 0.30))]))
    assert still.belief is not None and track.belief is None
    # Not dropped (no way carried): an object not where it is expected is lost, not guessed.
    track = _track("a", (0.40, 0.35))
    match_tracks([track], WorldState([_belief("b1", (0.15, 0.30))]))
    assert track.belief is None


def test_a_dropped_object_does_not_take_a_neighbour_that_another_track_expects():
    dropped = _track("a", (0.40, 0.35))
    dropped.carried_xy = (np.array([0.40, 0.35]), np.array([0.28, 0.03]))
    still = _track("c", (0.34, 0.18))
    match_tracks([dropped, still], WorldState([_belief("b1", (0.34, 0.19)), _belief("b2", (0.29, 0.04))]))
    assert still.belief is not None and still.belief.id == "b1"
    assert dropped.belief is not None and dropped.belief.id == "b2"
