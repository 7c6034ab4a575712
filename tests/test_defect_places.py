"""A defect seen in several captures (or as several blobs) counts once, at its place on the
part: blobs within the merge distance join, transitively; unplaced blobs stay apart."""

from cell.cycle import Defect
from cell.recipe.engine import one_place


def blob(capture, point):
    return Defect(capture, "dark", 10, 20.0, (0.0, 0.0), point)


def test_a_chain_of_close_blobs_is_one_place_named_by_its_first_blob():
    chain = [blob(3, (0.0, 0, 0)), blob(5, (1.6, 0, 0)), blob(0, (0.8, 0, 0))]  # 0-2-1 chain
    assert one_place(chain, 1.0) == [0, 0, 0]


def test_far_and_unplaced_blobs_are_places_of_their_own():
    ds = [blob(0, (0.0, 0, 0)), blob(1, (5.0, 0, 0)), blob(2, None), blob(3, (0.5, 0, 0))]
    assert one_place(ds, 1.0) == [0, 1, 2, 0]


def test_two_places_bridged_later_become_one():
    ds = [blob(0, (0.0, 0, 0)), blob(1, (1.8, 0, 0)), blob(2, (0.9, 0, 0))]
    assert one_place(ds, 1.0) == [0, 0, 0]
