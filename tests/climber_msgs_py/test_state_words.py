"""State words: the table ``unpack_state_words`` reads gives, for every int32 word and every
shape, what the bit-by-bit definition gives (the same fields, order, dtypes, shapes and values),
and unpacking what ``pack_state_words`` packed gives its fields back."""
import numpy as np
from hypothesis import given, strategies as st
from hypothesis.extra import numpy as hnp

from climber_msgs_py import layouts


@given(st.integers(0, 9).flatmap(lambda p: st.integers(1, 9).flatmap(
    lambda n: hnp.arrays(np.int32, (p, n)))))
def test_the_table_reads_every_word_as_its_bits_do(words):
    """Any int32 values (a robot of no legs has no words to read: an IndexError either way)."""
    got, want = layouts.unpack_state_words(words), layouts._fields_of_words(words)
    assert list(got) == list(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and got[k].shape == want[k].shape, k
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


@given(st.data(), st.integers(1, 6), st.integers(1, 8))
def test_unpacking_packed_words_gives_the_fields_back(data, p, n):
    cells = {k: data.draw(hnp.arrays(bool, (p, n))) for k in
             ("lift", "swing", "contact", "disabled", "power", "ret", "culprit")}
    moved = data.draw(hnp.arrays(np.int8, p, elements=st.integers(-1, 1)))
    failure = data.draw(hnp.arrays(np.int8, p, elements=st.integers(0, 3)))
    lost = data.draw(hnp.arrays(bool, n))
    words = layouts.pack_state_words(cells["lift"], cells["swing"], cells["contact"],
                                     cells["disabled"], moved, cells["power"], cells["ret"],
                                     cells["culprit"], failure, lost)
    f = layouts.unpack_state_words(words)
    for k, v in cells.items():
        np.testing.assert_array_equal(f[k], v, err_msg=k)
    np.testing.assert_array_equal(f["moved"], moved)
    np.testing.assert_array_equal(f["failure"], failure)
    np.testing.assert_array_equal(f["lost"], lost)
