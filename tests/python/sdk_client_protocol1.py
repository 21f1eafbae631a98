"""The manufacturer's Python SDK speaking Protocol 1.0 and 2.0 to `tendon sim` running
sim/mixed-protocols.ron (IDs 1, 2 on 1.0; 3, 4 on 2.0): prints what it saw as JSON.

Usage: sdk_client_protocol1.py PORT BAUD
"""
import json
import sys

from dynamixel_sdk import COMM_SUCCESS, GroupSyncWrite, PacketHandler, PortHandler


def main():
    port_path, baud = sys.argv[1], int(sys.argv[2])
    port = PortHandler(port_path)
    assert port.openPort(), "openPort"
    assert port.setBaudRate(baud), "setBaudRate"
    v1 = PacketHandler(1.0)
    v2 = PacketHandler(2.0)
    out = {}

    # 1.0's ping reads the model number (address 0) after the ping itself.
    out["v1_ping"] = {}
    for i in (1, 2, 3, 4):
        model, result, error = v1.ping(port, i)
        out["v1_ping"][str(i)] = {"result": result, "error": error, "model": model}
    out["v2_ping"] = {}
    for i in (1, 2, 3, 4):
        model, result, error = v2.ping(port, i)
        out["v2_ping"][str(i)] = {"result": result, "error": error, "model": model}

    value, result, error = v1.read1ByteTxRx(port, 2, 7)
    out["v1_read_id"] = {"result": result, "error": error, "value": value}
    result, error = v1.write1ByteTxRx(port, 1, 9, 255)
    out["v1_out_of_range"] = {"result": result, "error": error, "text": v1.getRxPacketError(error)}
    result, error = v1.write1ByteTxRx(port, 1, 9, 0)
    out["v1_write"] = {"result": result, "error": error}
    value, result, error = v1.read1ByteTxRx(port, 1, 9)
    out["v1_read_back"] = {"result": result, "error": error, "value": value}

    result, error = v1.regWriteTxRx(port, 2, 65, 1, [1])
    out["v1_reg_write"] = {"result": result, "error": error}
    led_before, _, _ = v1.read1ByteTxRx(port, 2, 65)
    v1.action(port, 254)
    led_after, result, error = v1.read1ByteTxRx(port, 2, 65)
    out["v1_action"] = {"before": led_before, "after": led_after, "result": result}

    sw = GroupSyncWrite(port, v1, 116, 4)
    sw.addParam(1, [0x10, 0x02, 0, 0])
    sw.addParam(2, [0x20, 0x03, 0, 0])
    out["v1_sync_write"] = {"result": sw.txPacket()}

    # GroupBulkRead passes 1.0's bulkReadTx an argument it does not take (SDK 4.x), so
    # the packet handler's own bulk read: `00`, then length, ID, address per servo,
    # and one status packet per servo in list order.
    result = v1.bulkReadTx(port, [4, 2, 116, 2, 1, 0], 6)
    goal, result_2, error_2 = v1.readRx(port, 2, 4)
    model, result_1, error_1 = v1.readRx(port, 1, 2)
    out["v1_bulk_read"] = {"result": result, "replies": [[result_2, error_2, goal], [result_1, error_1, model]]}

    out["comm_success"] = COMM_SUCCESS
    port.closePort()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
