/* Host side of the gcc build: the firmware's pins, UART and interrupts as C calls.
 *
 * thermo_casadi/firmware/hostboard.py loads this (with protocol.c, board.c and
 * hal.c, unchanged) as a shared library: it delivers received bytes and timer
 * ticks as the interrupts would, collects transmitted bytes, and answers pin
 * writes through a callback to the pin-level AD7715 / DAC8043 models.
 */
#include <stdint.h>
#include "mcu.h"
#include "board.h"

volatile uint8_t SCON, TMOD, TH0, TL0, TH1, TL1, PCON, SBUF;
volatile uint8_t TR0, TR1, ET0, ES, EA, RI, TI, PS;

void timer0_isr(void);
void uart_isr(void);

/* port latches as written by the firmware, and the levels outside circuits drive */
uint8_t hs_latch[4] = {0xFF, 0xFF, 0xFF, 0xFF};
uint8_t hs_outside[4] = {0xFF, 0xFF, 0xFF, 0xFF};
/* bytes sent by the UART since the host last collected them */
uint8_t hs_tx[4096];
uint32_t hs_tx_len;

typedef void (*pin_callback)(uint8_t port, uint8_t latch);
static pin_callback on_pins;

void hs_set_pin_callback(pin_callback cb) { on_pins = cb; }

void host_pin_write(uint8_t pin, uint8_t value)
{
    uint8_t port = pin >> 4, mask = (uint8_t)(1u << (pin & 7));
    uint8_t old = hs_latch[port];
    hs_latch[port] = value ? (old | mask) : (old & (uint8_t)~mask);
    if (hs_latch[port] != old && on_pins)
        on_pins(port, hs_latch[port]);
}

uint8_t host_pin_read(uint8_t pin)
{
    /* quasi-bidirectional 8051 pin: reads low if either side pulls it low */
    uint8_t port = pin >> 4;
    return (uint8_t)(((hs_latch[port] & hs_outside[port]) >> (pin & 7)) & 1);
}

void host_uart_tx(uint8_t b)
{
    if (hs_tx_len < sizeof hs_tx)
        hs_tx[hs_tx_len++] = b;
    TI = 1; /* the byte is out at once; the interrupt tells the main loop */
    uart_isr();
}

void hs_init(void) { board_init(); }
void hs_poll(void) { board_poll(); }

void hs_rx(uint8_t b)
{
    SBUF = b;
    RI = 1;
    uart_isr();
}

void hs_tick(uint32_t n)
{
    while (n--)
        timer0_isr();
}
