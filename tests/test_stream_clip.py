"""A long clip streamed in chunks (generate's progress bar) gives the frames of one push."""

import numpy as np
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model.streaming import StreamingReactor, stream_clip


def test_chunked_stream_equals_one_push_and_reports_progress():
    torch.manual_seed(0)
    model = random_model(micro_config(), dtype=torch.float32)
    actor = random_motion(27, seed=3)  # not a whole number of tokens: the last one is padded
    whole = StreamingReactor(model, seed=5)
    one = whole.push(np.concatenate([actor, np.repeat(actor[-1:], (-27) % model.r, 0)]))[:27]
    seen = []
    chunked = stream_clip(StreamingReactor(model, seed=5), actor, chunk=8, progress=seen.append)
    assert seen == [8, 8, 8, 3] and chunked.shape == (27, 56, 3)
    np.testing.assert_allclose(chunked, one, atol=1e-5)
