// The DBC (Vector CANdb++ text format) of the CAN protocol, generated from its one table,
// ldm::can::kMessages (firmware/include/ldm/can_protocol.hpp): node 1's ids, one BO_ per
// message, one SG_ per signal, value tables for the enumerated signals, the message comments
// and the protocol version as a network attribute. docs/can/ldm.dbc is this text (written by
// ldm-can-dbc, checked by tests/firmware/test_can_codec.cpp), so the table, the codec and the
// DBC cannot drift apart.
#pragma once

#include <string>
#include <string_view>

namespace ldm::host {

// The DBC of node 1 (node n adds (n - 1) << 5 to every id). Throws std::logic_error when the
// table holds something the format cannot say (a quote in a name or comment), or when a signal
// comment of dbc.cpp names a signal the table no longer has.
std::string make_dbc();

// Empty when `expected` and `actual` are the same text; else a short diff-like description of
// the first line where they differ ("line N:\n- expected\n+ actual"), for --check and the test.
std::string describe_difference(std::string_view expected, std::string_view actual);

}  // namespace ldm::host
