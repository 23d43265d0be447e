"""RenderProcess renders requests in a child process, pairs each result with its request's tag,
reuses the images of an unchanged request, and ends with `close`."""

import queue

import numpy as np
import pytest

from dwellcam.analysis.streaming.render_process import RenderProcess

WAIT = 120.0
"""s: the safety net of every wait (a spawned interpreter starts slowly on a loaded machine)."""


def counting_renderer(*, height: int, width: int):
    """(In the child) render(vector): an image of vector[0] with the render count in green."""
    renders = [0]

    def render(vector: np.ndarray) -> list[np.ndarray]:
        renders[0] += 1
        image = np.zeros((height, width, 3), np.uint8)
        image[..., 0] = int(vector[0])
        image[..., 1] = renders[0]
        return [image]

    return render


@pytest.fixture
def process():
    process = RenderProcess(
        factory=counting_renderer,
        factory_kwargs=dict(height=4, width=6),
        request_size=2,
        max_rate=1000.0,
    )
    yield process
    process.close()


def test_results_carry_their_tags_and_an_unchanged_request_reuses_its_images(process):
    results = queue.Queue()
    process.connect(lambda tag, images: results.put((tag, images)))
    assert process.wait_ready(WAIT)

    def answer(vector, tag):
        process.submit(np.array(vector, float), tag=tag)
        return results.get(timeout=WAIT)

    tag, (image,) = answer([7, 0], "first")
    assert tag == "first" and image.shape == (4, 6, 3)
    assert image[0, 0, 0] == 7 and image[0, 0, 1] == 1
    tag, (image,) = answer([7, 0], "again")  # the same pose: no new render
    assert tag == "again" and image[0, 0, 1] == 1
    tag, (image,) = answer([9, 0], "moved")
    assert tag == "moved" and image[0, 0, 0] == 9 and image[0, 0, 1] == 2
    assert len(process.render_seconds) == 2


def test_a_request_of_the_wrong_size_is_refused_and_close_ends_the_child(process):
    with pytest.raises(ValueError, match="2 values"):
        process.submit(np.zeros(3))
    assert process.wait_ready(WAIT) and process.alive
    process.close()
    assert not process.alive
    process.close()  # idempotent
