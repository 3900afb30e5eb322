"""``JointStateCodec`` (the raw CDR path of the 1 kHz nodes) against rclpy's own serializer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from dualarm_msgs_util.conversions import JointStateCodec, MessageError, joint_state_msg
from dualarm_msgs_util.names import JOINT_NAMES

NAME_SETS = ([], ["arm1_joint1"], list(JOINT_NAMES), ["a", "bb", "ccc", "dddd", "eeeee"])
STAMPS = (0, 1_000_000, 4_000_000_001, 1_797_302_836_010_627_872)
FIELDS = ((1, 1, 1), (1, 1, 0), (0, 0, 1), (0, 0, 0), (1, 0, 1))


@pytest.mark.parametrize("names", NAME_SETS)
def test_encoded_bytes_read_back_by_rclpy_as_the_same_message(names):
    rng = np.random.default_rng(len(names))
    c = JointStateCodec(names)
    for ns in STAMPS:
        for fields in FIELDS:
            vals = [rng.normal(size=len(names)) if f else None for f in fields]
            m = deserialize_message(c.encode(ns, *vals), JointState)
            assert list(m.name) == names and m.header.frame_id == ""
            assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == ns
            for f, v in zip(("position", "velocity", "effort"), vals):
                got = np.array(getattr(m, f))
                assert (v is None and got.size == 0) or np.array_equal(got, v)


@pytest.mark.parametrize("names", NAME_SETS)
def test_rclpy_serialized_messages_decode_to_their_values(names):
    rng = np.random.default_rng(10 + len(names))
    c = JointStateCodec(names)
    for ns in STAMPS:
        for fields in FIELDS:
            vals = [rng.normal(size=len(names)) if f else None for f in fields]
            got = c.decode(serialize_message(joint_state_msg(ns, names, *vals)), ())
            assert got[0] == ns
            for a, v in zip(got[1:], vals):
                assert (v is None and len(a) == 0) or np.array_equal(np.array(a), v)


def test_what_is_not_our_message_is_rejected_by_reason():
    c = JointStateCodec(JOINT_NAMES)
    ok = [0.1, 0.2, 0.3, 0.4]

    def reason(msg, required=("position", "velocity"), finite=True):
        with pytest.raises(MessageError) as exc:
            c.decode(
                serialize_message(msg) if not isinstance(msg, bytes) else msg, required, finite
            )
        return exc.value.reason

    assert reason(joint_state_msg(0, list(reversed(JOINT_NAMES)), ok, ok)) == "names"
    assert reason(joint_state_msg(0, list(JOINT_NAMES[:3]), ok[:3], ok[:3])) == "names"
    assert reason(joint_state_msg(0, JOINT_NAMES, ok, ok[:3])) == "length"
    assert reason(joint_state_msg(0, JOINT_NAMES, ok, None)) == "length"  # velocity required
    assert reason(joint_state_msg(0, JOINT_NAMES, ok, [0.0, math.nan, 0.0, 0.0])) == "non_finite"
    assert reason(joint_state_msg(0, JOINT_NAMES, ok, [0.0, math.inf, 0.0, 0.0])) == "non_finite"
    full = serialize_message(joint_state_msg(0, JOINT_NAMES, ok, ok, ok))
    assert reason(full[: len(full) - 20]) == "cdr"
    # a non-finite value passes when the caller judges it (the bridge counts it as missing)
    ns, _p, _v, eff = c.decode(
        serialize_message(joint_state_msg(5, JOINT_NAMES, ok, ok, [math.nan] * 4)), finite=False
    )
    assert ns == 5 and all(math.isnan(x) for x in eff)


def test_labelled_vectors_read_back_by_rclpy_as_labelled_msg_builds_them():
    from std_msgs.msg import Float64MultiArray

    from dualarm_msgs_util.conversions import LabelledCodec, labelled_msg, read_labelled
    from dualarm_msgs_util.layouts import DISTURBANCE_FIELDS, INTERACTION_FIELDS, TERMS_FIELDS

    rng = np.random.default_rng(3)
    for fields in (TERMS_FIELDS, INTERACTION_FIELDS, DISTURBANCE_FIELDS, JOINT_NAMES, ("a",)):
        values = rng.normal(size=len(fields)).tolist()
        m = deserialize_message(LabelledCodec(fields).encode(values), Float64MultiArray)
        want = labelled_msg(fields, values)
        assert m.layout.dim[0].label == want.layout.dim[0].label
        assert (m.layout.dim[0].size, m.layout.dim[0].stride) == (len(fields), len(fields))
        assert m.layout.data_offset == 0 and len(m.layout.dim) == 1
        assert read_labelled(m, fields).tolist() == values
    with pytest.raises(ValueError, match="2 values for 1 fields"):
        LabelledCodec(("a",)).encode([1.0, 2.0])
