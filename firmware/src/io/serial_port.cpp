// termios set-up shared by the serial report line (and, later, Modbus RTU where libmodbus does not do it).
#include "io/serial_port.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <termios.h>
#include <unistd.h>

namespace ranged {

namespace {
speed_t to_speed(int baud) {
    switch (baud) {
        case 1200: return B1200;
        case 2400: return B2400;
        case 4800: return B4800;
        case 9600: return B9600;
        case 19200: return B19200;
        case 38400: return B38400;
        case 57600: return B57600;
        case 115200: return B115200;
        case 230400: return B230400;
        case 460800: return B460800;
        case 921600: return B921600;
        default: return B0;
    }
}
}  // namespace

int open_serial_port(const SerialConfig& c, std::string& error) {
    // O_NONBLOCK for open only: a port without carrier must not hang start-up.
    const int fd = ::open(c.device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        error = c.device + ": cannot open: " + std::strerror(errno);
        return -1;
    }
    termios tio{};
    if (::tcgetattr(fd, &tio) != 0) {
        error = c.device + ": not a terminal device: " + std::strerror(errno);
        ::close(fd);
        return -1;
    }
    ::cfmakeraw(&tio);
    const speed_t sp = to_speed(c.baud);
    ::cfsetispeed(&tio, sp);
    ::cfsetospeed(&tio, sp);
    tio.c_cflag |= CLOCAL | CREAD;
    tio.c_cflag &= ~static_cast<tcflag_t>(PARENB | PARODD | CSTOPB | CRTSCTS);
    if (c.parity != 'N') tio.c_cflag |= PARENB;
    if (c.parity == 'O') tio.c_cflag |= PARODD;
    if (c.stop_bits == 2) tio.c_cflag |= CSTOPB;
    if (::tcsetattr(fd, TCSANOW, &tio) != 0) {
        error = c.device + ": cannot apply the line settings: " + std::strerror(errno);
        ::close(fd);
        return -1;
    }
    const int flags = ::fcntl(fd, F_GETFL);
    ::fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
    return fd;
}

}  // namespace ranged
