// libFuzzer target: any byte sequence as a Modbus TCP or RTU request must be answered or dropped safely.
// The first input byte picks the transport; the rest is the frame handed to ModbusHandler::handle.
#include <fcntl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>

#include <modbus/modbus.h>

#include "common/control.hpp"
#include "io/modbus_handler.hpp"

namespace {

struct Rig {
    ranged::ControlState control{{{"warn", 1.5, 0.05}, {"stop", 0.8, 0.05}}};
    ranged::ModbusHandler handler{control, /*write_enable=*/true, 2, 3};
    modbus_t* tcp = modbus_new_tcp("127.0.0.1", 1502);
    modbus_t* rtu = modbus_new_rtu("/dev/null", 19200, 'E', 8, 1);
    int sv[2] = {-1, -1};

    Rig() {
        socketpair(AF_UNIX, SOCK_STREAM, 0, sv);
        fcntl(sv[1], F_SETFL, O_NONBLOCK);
        modbus_set_socket(tcp, sv[0]);
        modbus_set_socket(rtu, sv[0]);
        modbus_set_slave(rtu, 1);
        modbus_set_response_timeout(tcp, 0, 1);  // as the servers do
        modbus_set_response_timeout(rtu, 0, 1);
    }
    void drain() const {
        uint8_t buf[4096];
        while (read(sv[1], buf, sizeof buf) > 0) {
        }
    }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static Rig rig;
    if (size < 1) return 0;
    const bool rtu = data[0] & 1;
    rig.handler.handle(rtu ? rig.rtu : rig.tcp, rtu ? ranged::ModbusTransport::Rtu : ranged::ModbusTransport::Tcp,
                       data + 1, size - 1);
    rig.drain();
    // Writes were applied to the control state: take them so the queue stays bounded.
    rig.control.take_count_resets();
    rig.control.take_latch_reset();
    return 0;
}
